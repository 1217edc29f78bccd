"""With the example GNC node attached, publishing at its rate, killed (SIGKILL) and restarted,
every service answers at once (issue 29's reproduction, 5 cycles): the
services used to share a callback group with the command subscriptions, whose callbacks
waited for the run's lock behind the tick and were served first; on one thread now, a tick
steps for at most 45 ms (ros/stepping.py)."""
import signal
import tempfile
import threading
import time
from pathlib import Path

from geometry_msgs.msg import WrenchStamped
from std_srvs.srv import SetBool, Trigger
from test_node import MISSION

from tethernet_ros.interface import CHASER_WRENCH, CLOSE, LAUNCH, PAUSE, RESET, STEP, resolved
from tethernet_ros.logs.tools import info

from ros_harness import NODE_START_S, Client, GncExampleProcess, NodeProcess, fresh_domain_id

# a failure deadline, not a measurement: the issue asks for every call answered within 1 s
# (the slowest measured here: a reset's 0.45 s at a load average of 5-6 on 2 cores, most of
# it building the new run); the node with the services in the commands' callback group left
# them uncalled for 5-11 s. 3 s tells the two apart and leaves a loaded CI machine room
ANSWER_S = 3.0
CYCLES = 5
# the schedule (wall s): the example killed this long after the launch, restarted
# this long after, the services called this long after the restart
KILL_AFTER_S, RESTART_AFTER_S, CALL_AFTER_S = 3.0, 1.5, 4.0
# how long the example's first commands may take after its start (a failure deadline:
# discovery plus one state period; the harness's other waits use 30 s on a loaded machine)
MATCHED_S = 30.0


class TimedCalls:
    """One kept client per service; each call sent once, its answer awaited ANSWER_S."""

    def __init__(self, client: Client):
        self.client, self.latencies = client, {}
        self.clients = {name: client.node.create_client(kind, resolved(name))
                        for kind, name in ((Trigger, LAUNCH), (Trigger, RESET), (SetBool, PAUSE),
                                           (Trigger, CLOSE), (Trigger, STEP))}
        for name, c in self.clients.items():
            assert c.wait_for_service(timeout_sec=NODE_START_S), name

    def __call__(self, name: str, request=None):
        c = self.clients[name]
        done = threading.Event()
        start = time.monotonic()
        future = c.call_async(request or c.srv_type.Request())
        future.add_done_callback(lambda _: done.set())
        answered = done.wait(ANSWER_S)
        latency = time.monotonic() - start
        assert answered, f'{name} unanswered after {ANSWER_S} s'
        self.latencies.setdefault(name, []).append(latency)
        return future.result()


def _commands_arrive(collector, timeout: float) -> None:
    """Wait for the example's next wrench (it is attached and publishing)."""
    n = len(collector.messages)
    collector.wait_for(lambda m: len(m) > n, timeout)


def test_services_answer_while_the_gnc_node_dies_and_restarts():
    domain = fresh_domain_id()
    logs = Path(tempfile.mkdtemp(prefix='tethernet_test_logs_'))
    node = NodeProcess(MISSION, f'log.directory:={logs}', 'node.real_time_factor:=4.0',
                       'solver.duration_s:=25.0', 'detumble.enabled:=false', domain_id=domain)
    client = Client(domain)
    gnc = None
    try:
        client.call(Trigger, resolved(RESET), timeout=NODE_START_S)  # waits for the node
        wrenches = client.subscribe(WrenchStamped, resolved(CHASER_WRENCH))
        call = TimedCalls(client)
        # every client answered once before the cycles (a first response to a new client can
        # be dropped by Fast DDS, docs: ECOSYSTEM; that is not the node's answer time)
        for name in (STEP, CLOSE, RESET):
            call(name)
        assert not call(PAUSE, SetBool.Request(data=True)).success  # nothing to pause: idle
        call.latencies.clear()
        gnc = GncExampleProcess(domain_id=domain)
        for cycle in range(CYCLES):
            answer = call(LAUNCH)
            assert answer.success, f'cycle {cycle}: {answer.message}'
            if cycle == 0:  # attached and commanding (a restarted example ignores a new
                _commands_arrive(wrenches, MATCHED_S)  # run until it passes its last stamp)
                first = len(wrenches.messages)
            time.sleep(KILL_AFTER_S)  # the schedule, not a synchronisation
            gnc.proc.send_signal(signal.SIGKILL)
            gnc.proc.wait()
            time.sleep(RESTART_AFTER_S)
            gnc = GncExampleProcess(domain_id=domain)
            time.sleep(CALL_AFTER_S)
            # the run may still be stepping or have finished (25 s at factor 4 is 6.25 s of
            # wall time if the solver keeps up): pause and close are accepted or refused by
            # its state, answered either way
            if call(PAUSE, SetBool.Request(data=True)).success:
                assert call(PAUSE, SetBool.Request(data=False)).success, cycle
            call(CLOSE)
            assert not call(STEP).success  # not in lockstep: refused, but answered
            assert call(RESET).success, cycle
        assert len(wrenches.messages) > first  # the restarted examples commanded too
        worst = {name: max(v) for name, v in call.latencies.items()}
        print(f'slowest answers (s) over {CYCLES} cycles: '
              + ', '.join(f'{name} {t:.3f}' for name, t in worst.items()))
    finally:
        if gnc is not None:
            gnc.proc.kill()
            gnc.proc.wait()
        client.close()
        assert node.stop() == 0, node.output()
    bags = sorted(p for p in logs.iterdir() if p.is_dir())
    assert len(bags) == CYCLES
    for bag in bags:  # every run's log closed by its reset: summary, index, result
        report = info(bag)
        assert report['bag'] == str(bag) and report['result'] is not None, bag
        assert sum(report['result']['published'].values()) == report['messages'], bag
