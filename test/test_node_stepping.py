"""capture_node in this process, not spun (its callbacks called as the executor calls them):
parameter changes wait for the next tick; lockstep's `~/step` takes the commands already
delivered through rclpy's internal take (ros/stepping.py); paced ticks publish the markers at
the instants the net falls asleep and wakes."""
import time

import pytest
import rclpy
from mcap.reader import make_reader
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from tethernet_ros.capture.run import CaptureRun
from tethernet_ros.config import Config
from tethernet_ros.interface import CLOCK, NET_MARKERS, WINCH_TENSION, resolved
from tethernet_ros.ros.node import CaptureNode
from tethernet_ros.ros.publishing import RELIABLE
from tethernet_ros.ros.stepping import take_delivered

from ros_harness import claimed_domain

# how long a message published in this process may take to reach a subscription of it (a
# failure deadline: delivery is a few ms; discovery took up to 2.7 s, docs: ECOSYSTEM)
DELIVERY_S = 15.0
POLL_S = 0.01  # rclpy has no public event for "delivered, not yet taken": polled


@pytest.fixture
def node(tmp_path):
    with claimed_domain() as domain:
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain,
                   args=['--ros-args', '-p', f'log.directory:={tmp_path}'])
        n = CaptureNode(context=context)
        yield n
        n.destroy_node()
        rclpy.try_shutdown(context=context)


def _poll(what, timeout: float = DELIVERY_S):
    deadline = time.monotonic() + timeout
    while not (value := what()) and time.monotonic() < deadline:
        time.sleep(POLL_S)
    assert value, f'not within {timeout} s'
    return value


def test_parameter_changes_are_checked_at_once_and_applied_at_the_next_tick(node):
    """The on-set callback only checks and queues; the configuration, the timer's period and
    the pacer change at the next tick (or service)."""
    before, period_ns = node.cfg, node._timer.timer_period_ns
    node.pacer.last_wall_s = 1.0  # as after a tick: the lockstep change restarts the pacer
    results = node.set_parameters([Parameter('node.step_rate_hz', value=50.0),
                                   Parameter('node.real_time_factor', value=1.5),
                                   Parameter('node.lockstep', value=True)])
    assert all(r.successful for r in results)
    assert node.cfg is before and node._timer.timer_period_ns == period_ns
    assert node.pacer.last_wall_s == 1.0
    node._tick()
    n = node.cfg.node
    assert (n.step_rate_hz, n.real_time_factor, n.lockstep) == (50.0, 1.5, True)
    assert node._timer.timer_period_ns == 20_000_000  # 1 / 50 Hz
    assert node.pacer.last_wall_s is None


def test_lockstep_takes_delivered_commands_through_rclpy_take_message(node):
    """Rclpy has no public take: take_delivered drains a subscription through
    `sub.handle.take_message`; if rclpy changes it, this fails."""
    node.set_parameters([Parameter('node.lockstep', value=True)])
    node._tick()
    sender = rclpy.create_node('tethernet_test_sender', context=node.context)
    try:
        pub = sender.create_publisher(Float64, resolved(WINCH_TENSION), RELIABLE)
        sub = next(s for s in node._command_subs if s.topic_name == resolved(WINCH_TENSION))
        _poll(lambda: pub.get_subscription_count())
        pub.publish(Float64(data=12.5))
        taken = _poll(lambda: list(take_delivered(sub)))
        assert [deserialize_message(data, Float64).data for data in taken] == [12.5]
        # the node's next tick takes what the subscription holds (never spun here: the
        # executor's callback never ran), and ~/step refuses while the run is idle
        pub.publish(Float64(data=7.0))
        received = node.commands.counts['winch_received']

        def ticked():
            node._tick()
            return node.commands.counts['winch_received'] > received
        _poll(ticked)
        assert node.commands.counts['winch_received'] == received + 1 and not node._queued
        assert not list(take_delivered(sub))
        answer = node._on_step(Trigger.Request(), Trigger.Response())
        assert not answer.success and 'launch' in answer.message
    finally:
        sender.destroy_node()


# the net asleep at every record instant the line has closed with it on the body: towing.*
# at their limits (sleep_speed_mps 10, the largest allowed; hold 0.01 s and margin 0, the
# least), seed 0 falls asleep at 5.67 s and the tension wakes it twice by 6.3 s (measured
# in-process)
RESTLESS = {'towing.net_model': 'rigid', 'towing.sleep_speed_mps': 10.0,
            'towing.sleep_hold_s': 0.01, 'towing.sleep_tension_margin': 0.0,
            'detumble.enabled': False, 'solver.duration_s': 7.5}


def _turns(cfg: Config) -> tuple[set[int], set[int]]:
    """The record instants (ns) the net falls asleep or wakes in a run of cfg (CaptureRun
    alone: the node's run without commands is the same run), and those it is asleep at."""
    run = CaptureRun(cfg)
    run.launch()
    turns, asleep, was = set(), set(), False
    while run.running:
        run.advance(run.stride)
        t_ns = int(round(run.time_s * 1e9))
        if run.solver.asleep != was:
            turns.add(t_ns)
            was = run.solver.asleep
        if was:
            asleep.add(t_ns)
    return turns, asleep


def test_paced_ticks_publish_the_markers_at_each_turn_of_the_net(node):
    """Paced, a tick steps several control periods and publishes at its end; the markers of
    the net's falling asleep and waking go out at the record instant it turned, and with
    node.asleep_markers_rate_hz 0 no other marker while it sleeps."""
    node.set_parameters([Parameter(k, value=v) for k, v in RESTLESS.items()]
                        + [Parameter('node.real_time_factor', value=100.0),
                           Parameter('node.asleep_markers_rate_hz', value=0.0)])
    node._tick()  # the node.* changes
    assert node._on_reset(Trigger.Request(), Trigger.Response()).success
    assert node._on_launch(Trigger.Request(), Trigger.Response()).success
    while not node.run.finished:
        node._tick()  # as fast as the loop calls it: up to MAX_TICK_SIM_S (0.1 s) a tick
    node.close_log()
    turns, asleep = _turns(node.run.cfg)
    assert len(turns) >= 4  # asleep and awake at least twice each (measured: 5 turns)
    stamps, ticks = [], set()  # the markers' and the ticks' (/clock, once a tick) times
    for path in node.log.files:
        with open(path, 'rb') as fh:
            for _, c, m in make_reader(fh).iter_messages():
                if c.topic == resolved(NET_MARKERS):
                    stamps.append(m.log_time)
                elif c.topic == CLOCK:
                    ticks.add(m.log_time)
    assert turns <= set(stamps)
    assert turns - ticks  # some turned between two ticks' publications: marked all the same
    # asleep, only at the sleep's instant, and at the run's end (everything goes out once)
    assert {t for t in stamps if t in asleep} <= turns | {int(round(node.run.time_s * 1e9))}
