"""Capture-node benchmark: prints one JSON object. Run: python bench/node.py

For subdivisions 1, 2 and 4, the default mission (contact on), markers at 30 Hz and block
states at 100 Hz: the real-time factor held at a target of 1 over WINDOW_S of wall time (from
/clock), the CPU time the node used and where its wall time went (`wall_fraction`: solver,
building messages, publishing, logging, idle, from its diagnostics); the largest factor it
sustains (target 0 = as fast as possible) against the factor `tethernet simulate` reaches
over the same simulated span; the rates at which markers, block states and ticks (/clock,
one a tick) arrived at a subscriber (`received_hz`); and the time from process start to the
first marker (warm numba cache). Rows with
`live_view: true` run the same with the Foxglove live view on and a WebSocket client
subscribed to every channel (so the node encodes every scene): their CPU time against the
row without it is the live view's cost, as a fraction of the step budget (one CPU second per
wall second). The truss-only ns per element-step of the paper's deployment (bench/towing.py's)
is measured before and after, beside the rows.
"""
from __future__ import annotations

import asyncio
import json
import os
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'test'))
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from towing import truss_only_ns  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from ros_harness import NODE, Client, NodeProcess, fresh_domain_id  # noqa: E402

WINDOW_S = 20.0
MISSION = ROOT / 'config' / 'default.yaml'


def _sim(msg) -> float:
    return msg.clock.sec + 1e-9 * msg.clock.nanosec


def _cpu_s(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def _watch(port: int, stop: threading.Event, received: list) -> None:
    """A Foxglove client subscribed to every channel until `stop`; counts binary frames."""
    import websockets

    async def watch():
        for _ in range(100):  # the server starts with the node
            try:
                ws = await websockets.connect(f'ws://127.0.0.1:{port}',
                                              subprotocols=['foxglove.sdk.v1'])
                break
            except OSError:
                await asyncio.sleep(0.2)
        async with ws:
            while not stop.is_set():
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.5)
                except asyncio.TimeoutError:
                    continue
                except websockets.ConnectionClosed:  # the node stopped
                    return
                if isinstance(frame, str):
                    message = json.loads(frame)
                    if message['op'] == 'advertise':
                        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                            {'id': k, 'channelId': c['id']}
                            for k, c in enumerate(message['channels'])]}))
                elif frame[0] == 1:
                    received.append(len(frame))
    asyncio.run(watch())


def _wall_parts(msg) -> dict[str, float]:
    """The node's cumulative wall time per part (diagnostics wall_<part>_s), in s."""
    values = {kv.key: kv.value for kv in msg.status[0].values}
    return {key[5:-2]: float(v) for key, v in values.items()
            if key.startswith('wall_') and key.endswith('_s')}


def simulate_factor(subdivisions: int, sim_s: float) -> float:
    """The real-time factor `tethernet simulate` reaches over the first sim_s of the case."""
    from tethernet_ros.capture.simulation import simulate
    from tethernet_ros.config import load_config
    cfg = load_config(MISSION, [f'net.subdivisions={subdivisions}',
                                f'solver.duration_s={sim_s:.3f}'])
    return sim_s / simulate(cfg).wall_s


def run(subdivisions: int, rtf: float, live: bool = False) -> dict:
    domain = fresh_domain_id()
    start = time.perf_counter()
    logs = tempfile.mkdtemp(prefix='tethernet_bench_logs_')  # the node logs, as in use
    port = _free_port() if live else 0
    proc = NodeProcess(MISSION, f'net.subdivisions:={subdivisions}',
                       f'node.real_time_factor:={rtf}', 'solver.duration_s:=600.0',
                       f'log.directory:={logs}', f'live.foxglove_port:={port}',
                       domain_id=domain)
    client = Client(domain)
    stop, received = threading.Event(), []
    watcher = threading.Thread(target=_watch, args=(port, stop, received), daemon=True)
    if live:
        watcher.start()
    try:
        markers = client.subscribe(MarkerArray, f'{NODE}/net_markers')
        markers.latest(timeout=60.0)
        first_marker_s = time.perf_counter() - start
        clock = client.subscribe(Clock, '/clock')
        diagnostics = client.subscribe(DiagnosticArray, '/diagnostics')
        blocks = client.subscribe(JointState, f'{NODE}/blocks/state')
        client.call(Trigger, f'{NODE}/launch')
        clock.wait_for(lambda m: m and _sim(m[-1]) > 0.0, timeout=30.0)
        cpu0, wall0, sim0 = _cpu_s(proc.proc.pid), time.perf_counter(), _sim(clock.latest())
        parts0 = _wall_parts(diagnostics.latest(timeout=10.0))
        counts0 = [len(c.messages) for c in (markers, blocks, clock)]
        time.sleep(WINDOW_S)  # the measurement window
        cpu1, wall1, sim1 = _cpu_s(proc.proc.pid), time.perf_counter(), _sim(clock.latest())
        counts1 = [len(c.messages) for c in (markers, blocks, clock)]
        parts1 = _wall_parts(diagnostics.latest(timeout=10.0))
        wall = wall1 - wall0
        share = {part: (parts1[part] - parts0[part]) / wall for part in parts0}
        share['idle'] = 1.0 - sum(share.values())
        return {'subdivisions': subdivisions, 'real_time_factor_target': rtf,
                'live_view': live, 'live_messages_received': len(received),
                'real_time_factor_achieved': (sim1 - sim0) / wall,
                'sim_s_covered': [sim0, sim1], 'cpu_s_per_wall_s': (cpu1 - cpu0) / wall,
                'wall_fraction': share, 'start_to_first_marker_s': first_marker_s,
                'received_hz': {name: (b - a) / wall for name, a, b in
                                zip(('markers', 'blocks_state', 'ticks'), counts0, counts1)}}
    finally:
        stop.set()
        client.close()
        proc.stop()
        if live:
            watcher.join(timeout=10.0)


def main() -> None:
    truss_ns = [truss_only_ns()]
    rows = []
    for sub in (1, 2, 4):
        rows.append(run(sub, 1.0))
        rows.append(run(sub, 1.0, live=True))
        fastest = run(sub, 0.0)
        fastest['simulate_real_time_factor'] = simulate_factor(sub, fastest['sim_s_covered'][1])
        fastest['node_vs_simulate'] = (fastest['real_time_factor_achieved']
                                       / fastest['simulate_real_time_factor'])
        rows.append(fastest)
    cost = {f'subdivisions_{sub}': live['cpu_s_per_wall_s'] - plain['cpu_s_per_wall_s']
            for sub, plain, live in ((r['subdivisions'], r, q) for r, q in zip(rows, rows[1:])
                                     if not r['live_view'] and q['live_view']
                                     and r['real_time_factor_target'] == 1.0)}
    truss_ns.append(truss_only_ns())
    print(json.dumps({'benchmark': 'node', 'window_s': WINDOW_S, 'case': MISSION.name,
                      'markers_hz': 30, 'blocks_hz': 100,
                      'truss_only_ns_per_element_step_before_after': truss_ns, 'rows': rows,
                      'live_view_cpu_fraction_of_step_budget': cost}, indent=2))


if __name__ == '__main__':
    main()
