"""capture_node with the net asleep on the target (towing.net_model rigid, docs/model.md
section 13) over DDS: the markers and the live scene slow to node.asleep_markers_rate_hz and go
out at the instants it falls asleep and wakes, `~/wake_net` wakes it (and refuses when it
cannot), /diagnostics and `~/metrics` say so, the bag has what was published. One lockstep
run of the default mission with the towing schedule (seed 0: asleep at 20.05 s, woken by the
pull's direction at 23.46 s when left alone, measured in-process)."""
import asyncio
import json
import socket
import struct
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from mcap.reader import make_reader
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from tethernet_ros.interface import (
    DIAGNOSTICS,
    LAUNCH,
    METRICS,
    NET_MARKERS,
    RESET,
    STEP,
    WAKE_NET,
    resolved,
)
from tethernet_ros.live.streamer import SCENE_TOPIC

from conftest import CONFIG_DIR
from ros_harness import NODE_START_S, Client, NodeProcess, diagnostic_values, fresh_domain_id

MISSION = CONFIG_DIR / 'default.yaml'
STEP_PERIODS = 10  # control periods a ~/step: within the publishers' history (depth 10), so
# a loaded reader misses none of a step's messages; not a divisor of the asleep slots' 48
WINDOW_STEPS = 10  # the steps asleep before the command, and after it: 1.04 s each
MARKERS_HZ, ASLEEP_HZ = 30.0, 2.0  # node.markers_rate_hz, node.asleep_markers_rate_hz defaults
OVERRIDES = ('node.lockstep:=true', 'towing.net_model:=rigid', 'detumble.enabled:=false',
             'solver.duration_s:=30.0', f'node.step_periods:={STEP_PERIODS}',
             'node.diagnostics_rate_hz:=20.0',
             # the topics this test does not read, slowed (the run's physics is unchanged)
             'node.blocks_rate_hz:=1.0', 'node.state_rate_hz:=1.0')
# how long the node may take to step a call (a failure deadline, not a measurement: 100
# periods took 1-3 s here at a load average of 3 on 2 cores)
STEP_S = 120.0


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


class LiveScenes:
    """A Foxglove WebSocket client in a thread: the log times of every scene it gets and of
    every server time frame, until `stop()`."""

    def __init__(self, port: int):
        self.port, self.scenes, self.times = port, [], []
        self._stop = threading.Event()
        self.subscribed = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True)
        self._thread.start()

    async def _run(self):
        import websockets
        async with websockets.connect(f'ws://127.0.0.1:{self.port}',
                                      subprotocols=['foxglove.sdk.v1']) as ws:
            while not self._stop.is_set():
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.5)  # to see the stop
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    message = json.loads(frame)
                    if message['op'] == 'advertise':
                        for c in message['channels']:
                            if c['topic'] == SCENE_TOPIC:
                                await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                                    {'id': 0, 'channelId': c['id']}]}))
                                self.subscribed.set()
                elif frame[0] == 1:  # message data: subscription id, log time, payload
                    self.scenes.append(struct.unpack_from('<IQ', frame, 1)[1])
                elif frame[0] == 2:  # server time
                    self.times.append(struct.unpack_from('<Q', frame, 1)[0])

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=30.0)


@dataclass
class Run:
    """What one rigid run showed: per control period p (index into `period_ns`) the net's
    state from `~/metrics`, the markers' stamps, the services' answers, diagnostics."""

    period_ns: list[int] = field(default_factory=list)  # the stamp of period p
    asleep: list[bool] = field(default_factory=list)     # ~/metrics net_asleep at p
    share: list[float] = field(default_factory=list)     # ~/metrics net_asleep_share at p
    markers_ns: list[int] = field(default_factory=list)  # every marker array, as received
    bag_markers_ns: list[int] = field(default_factory=list)
    scenes_ns: list[int] = field(default_factory=list)   # the live view's scenes
    server_ns: list[int] = field(default_factory=list)   # the live view's clock
    answers: dict = field(default_factory=dict)          # service answers by moment
    diag: dict = field(default_factory=dict)             # diagnostics values by moment
    wake_p: int = -1   # the period of the commanded wake
    end_p: int = -1    # the last period every marker of which has arrived


def _step(client, metrics):
    """One ~/step; the metrics up to its last period (it answers once they are out)."""
    answer = client.call(Trigger, resolved(STEP), timeout=STEP_S)
    assert answer.success, answer.message
    t_ns = round(float(answer.message.split()[2]) * 1e9)  # to the microsecond
    return metrics.wait_for(lambda m: m[-1] if m and abs(_ns(m[-1].header.stamp) - t_ns)
                            < 1_000 else None, timeout=STEP_S)


def _diagnostic_after(diag, n: int, predicate=lambda v: True) -> dict:
    """The values of the first diagnostics message after the n-th one to satisfy predicate."""
    return diag.wait_for(lambda m: next((v for v in map(diagnostic_values, m[n:])
                                         if predicate(v)), None))


@pytest.fixture(scope='module')
def rigid() -> Run:
    domain, port = fresh_domain_id(), _free_port()
    logs = Path(tempfile.mkdtemp(prefix='tethernet_test_sleep_'))
    node = NodeProcess(MISSION, f'log.directory:={logs}', f'live.foxglove_port:={port}',
                       *OVERRIDES, domain_id=domain)
    client, live, out = Client(domain), None, Run()
    try:
        client.call(Trigger, resolved(RESET), timeout=NODE_START_S)  # waits for the node
        markers = client.subscribe(MarkerArray, resolved(NET_MARKERS), depth=5000)
        metrics = client.subscribe(JointState, resolved(METRICS), depth=5000)
        diag = client.subscribe(DiagnosticArray, DIAGNOSTICS)
        live = LiveScenes(port)
        assert live.subscribed.wait(30.0), 'the live view never advertised its scene'
        wake = lambda: client.call(Trigger, resolved(WAKE_NET))  # noqa: E731
        out.answers['idle'] = wake()
        assert client.call(Trigger, resolved(LAUNCH)).success
        last = _step(client, metrics)
        index = last.name.index('net_asleep')
        while last.position[index] != 1.0:  # asleep at the last period of a step
            last = _step(client, metrics)
        for _ in range(WINDOW_STEPS):  # further, asleep
            last = _step(client, metrics)
        wake_ns = _ns(last.header.stamp)
        n = len(diag.messages)
        out.diag['asleep'] = _diagnostic_after(diag, n, lambda v: abs(
            float(v['sim_time_s']) - wake_ns * 1e-9) < 1e-4)  # printed to 0.1 ms
        out.answers['asleep'] = wake()
        n = len(diag.messages)
        out.diag['woken'] = _diagnostic_after(diag, n, lambda v: v['net_asleep'] == 'False')
        out.answers['awake'] = wake()
        n = len(diag.messages)
        out.diag['refused'] = _diagnostic_after(diag, n + 1)  # sent after the refusal
        for _ in range(WINDOW_STEPS):
            last = _step(client, metrics)
        end_ns = _ns(last.header.stamp)  # the window compared ends here
        # a marker after the window's end (asleep, the next slot may be 48 periods on): all
        # the markers before it have arrived
        after = lambda m: any(_ns(a.markers[0].header.stamp) > end_ns for a in m)  # noqa: E731
        while not after(list(markers.messages)):
            _step(client, metrics)
        markers.wait_for(after)
        assert client.set_parameter('towing.net_model', 'full').successful
        assert client.call(Trigger, resolved(RESET)).success  # the rigid run's bag closes
        out.answers['full'] = wake()
        n = len(diag.messages)
        out.diag['full'] = _diagnostic_after(diag, n, lambda v: v['net_model'] == 'full')
        by_stamp = {}
        for msg in metrics.messages:  # the reset's and the launch's t = 0 alike
            values = dict(zip(msg.name, msg.position))
            by_stamp[_ns(msg.header.stamp)] = (values['net_asleep'], values['net_asleep_share'])
        out.period_ns = sorted(by_stamp)
        out.asleep = [by_stamp[ns][0] == 1.0 for ns in out.period_ns]
        out.share = [by_stamp[ns][1] for ns in out.period_ns]
        out.wake_p, out.end_p = out.period_ns.index(wake_ns), out.period_ns.index(end_ns)
        out.markers_ns = [_ns(a.markers[0].header.stamp) for a in markers.messages]
    finally:
        if live is not None:
            live.stop()
            out.scenes_ns, out.server_ns = live.scenes, live.times
        client.close()
        assert node.stop() == 0, node.output()
    bags = [p for p in logs.glob('*/*.mcap')]
    assert len(bags) == 1, bags  # one launch, one bag
    with open(bags[0], 'rb') as fh:
        out.bag_markers_ns = [message.log_time for _, channel, message in
                              make_reader(fh).iter_messages()
                              if channel.topic == resolved(NET_MARKERS)]
    return out


def _windows(run: Run) -> list[tuple[bool, int, int]]:
    """(asleep, first period, last period) of each stretch of the net's state the markers
    show, to the window's end: the commanded wake at wake_p ends a sleep there (the metrics of
    that period went out before it)."""
    shown = list(run.asleep[:run.end_p + 1])
    shown[run.wake_p] = False
    out, start = [], 1  # from the first period after the launch (t = 0 is the reset's too)
    for p in range(2, len(shown) + 1):
        if p == len(shown) or shown[p] != shown[start]:
            out.append((shown[start], start, p - 1))
            start = p
    return out


def _in(run: Run, stamps: list[int], first: int, last: int) -> list[int]:
    """The periods of `stamps` from period `first` to `last`, in order received."""
    lo, hi = run.period_ns[first], run.period_ns[last]
    return [run.period_ns.index(ns) for ns in stamps if lo <= ns <= hi]


def _every(run: Run, rate_hz: float) -> int:
    """Control periods between messages at rate_hz on simulated time (ros/publishing.py's
    _periods), from the measured period."""
    interval_s = (run.period_ns[-1] - run.period_ns[0]) * 1e-9 / (len(run.period_ns) - 1)
    return max(1, round(1.0 / (rate_hz * interval_s)))


def test_the_run_fell_asleep_and_was_woken_by_the_command(rigid):
    windows = _windows(rigid)
    states = [asleep for asleep, _, _ in windows]
    # awake to the sleep, asleep to the command, awake again: the woken net is judged anew
    # (towing.sleep_hold_s, 0.5 s, after the wake at the earliest), and asleep again
    assert states == [False, True, False, True], windows
    (_, _, _), (_, slept, woke), (_, again, awake_to), _ = windows
    assert woke + 1 == rigid.wake_p
    assert (rigid.period_ns[awake_to + 1] - rigid.period_ns[again]) * 1e-9 >= 0.5 - 1e-6
    # seed 0 falls asleep at 18.68 s (in-process, measured): the node's run is the same run
    assert rigid.period_ns[slept] * 1e-9 == pytest.approx(18.68, abs=0.01)
    assert rigid.wake_p - slept > 2 * _every(rigid, ASLEEP_HZ)  # room for asleep slots


def _expected(run: Run, every_awake: int, every_asleep: int) -> list[int]:
    """The periods the markers go out at, by the rule: at every `every` periods of the
    state shown, and at each turn (the sleep, the commanded wake) whether on a slot or not."""
    out = []
    for asleep, first, last in _windows(run):
        every = every_asleep if asleep else every_awake
        turn = [first] if first > 1 else []
        out += turn + [p for p in range(first + len(turn), last + 1) if p % every == 0]
    return out


def test_markers_go_out_at_the_asleep_rate_and_at_each_turn(rigid):
    """The exact periods on simulated time, once each: awake every 3rd period, asleep every
    48th, and the instant of each turn (the refused ~/wake_net added none)."""
    every_awake, every_asleep = _every(rigid, MARKERS_HZ), _every(rigid, ASLEEP_HZ)
    assert (every_awake, every_asleep) == (3, 48)  # 30 and 2 Hz on a 10.43 ms period
    got = _in(rigid, rigid.markers_ns, 1, rigid.end_p)
    assert got == _expected(rigid, every_awake, every_asleep)
    (_, _, _), (_, slept, _), *_ = _windows(rigid)
    assert slept in got and got.count(rigid.wake_p) == 1
    assert slept % every_asleep and rigid.wake_p % every_asleep  # neither on a slot


def test_markers_per_simulated_second_drop_while_asleep(rigid):
    (_, a0, a1), (_, s0, s1), *_ = _windows(rigid)
    awake_s = (rigid.period_ns[a1] - rigid.period_ns[a0]) * 1e-9
    asleep_s = (rigid.period_ns[s1] - rigid.period_ns[s0]) * 1e-9
    awake_rate = len(_in(rigid, rigid.markers_ns, a0, a1)) / awake_s
    asleep_rate = len(_in(rigid, rigid.markers_ns, s0, s1)) / asleep_s
    print(f'markers per simulated second: awake {awake_rate:.2f} over {awake_s:.2f} s, '
          f'asleep {asleep_rate:.2f} over {asleep_s:.2f} s')
    # awake: every 3rd 10.43 ms period, 31.97 Hz (to within one marker over 20 s); asleep:
    # every 48th (2.00 Hz: one slot more or less in the window), plus the sleep instant's
    assert awake_rate == pytest.approx(31.97, abs=1.0 / awake_s)
    assert abs(asleep_rate - ASLEEP_HZ - 1.0 / asleep_s) <= 1.0 / asleep_s


def test_wake_net_wakes_the_sleeping_net_and_refuses_otherwise(rigid):
    a = rigid.answers
    assert a['asleep'].success and 'woken' in a['asleep'].message, a['asleep'].message
    for moment, why in (('idle', 'the net is awake'), ('awake', 'the net is awake'),
                        ('full', 'towing.net_model is full')):
        assert not a[moment].success, moment
        assert a[moment].message.startswith('wake_net refused, nothing changed: ' + why), (
            moment, a[moment].message)


def test_diagnostics_report_the_model_the_sleep_and_the_wakes_by_cause(rigid):
    d = rigid.diag
    wakes = {m: {c: int(d[m][f'net_wakes_{c}']) for c in ('tension', 'direction', 'command')}
             for m in d}
    assert d['asleep']['net_model'] == 'rigid' and d['asleep']['net_asleep'] == 'True'
    assert int(d['asleep']['net_sleeps']) == 1
    assert wakes['asleep'] == {'tension': 0, 'direction': 0, 'command': 0}
    # the share of the run asleep: from the sleep to the wake's period, of the time then
    (_, _, _), (_, slept, _), *_ = _windows(rigid)
    t_sleep, t_wake = (rigid.period_ns[p] * 1e-9 for p in (slept, rigid.wake_p))
    share = (t_wake - t_sleep) / t_wake
    assert float(d['asleep']['net_asleep_share']) == pytest.approx(share, abs=1e-4)  # 4 places
    assert d['woken']['net_asleep'] == 'False'
    assert wakes['woken'] == {'tension': 0, 'direction': 0, 'command': 1}
    # the refusal changed nothing: the same values a diagnostics period later
    assert {k: v for k, v in d['refused'].items() if k.startswith('net_')} == {
        k: v for k, v in d['woken'].items() if k.startswith('net_')}
    assert d['refused']['sim_time_s'] == d['woken']['sim_time_s'] == d['asleep']['sim_time_s']
    assert d['full']['net_model'] == 'full' and d['full']['net_asleep'] == 'False'
    assert wakes['full'] == {'tension': 0, 'direction': 0, 'command': 0}


def test_metrics_carry_the_net_asleep_and_its_share(rigid):
    (_, a0, a1), (_, slept, woke), *_ = _windows(rigid)
    assert not any(rigid.asleep[a0:a1 + 1]) and all(rigid.asleep[slept:woke + 2])
    assert set(rigid.share[a0:a1 + 1]) == {0.0}
    t_sleep, t_wake = (rigid.period_ns[p] * 1e-9 for p in (slept, rigid.wake_p))
    # asleep_s counts the steps from the sleep's record instant: the share at the wake's
    assert rigid.share[rigid.wake_p] == pytest.approx((t_wake - t_sleep) / t_wake, rel=1e-9)
    assert not rigid.asleep[rigid.wake_p + 1]  # the command's wake, in the next period


def test_the_bag_has_every_marker_published(rigid):
    assert (_in(rigid, rigid.bag_markers_ns, 1, rigid.end_p)
            == _in(rigid, rigid.markers_ns, 1, rigid.end_p))


def test_the_live_scene_follows_the_markers_and_its_clock_every_period(rigid):
    (_, slept, woke) = _windows(rigid)[1]
    assert (_in(rigid, rigid.scenes_ns, 1, rigid.end_p)
            == _in(rigid, rigid.markers_ns, 1, rigid.end_p))
    # the server's clock moved at every period while the scene waited (lockstep: /clock at
    # every period), not only with the scenes
    assert set(rigid.period_ns[slept:woke + 1]) <= set(rigid.server_ns)
