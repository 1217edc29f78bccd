"""capture_node through a whole tow in real time: prints and writes one JSON object.

Run: python bench/node_tow.py [--subdivisions 4] [--from-s 30] [--set KEY:=VALUE ...]

The default mission (180 s, `towing.net_model` rigid unless --set says otherwise) flown by
the real node at `node.real_time_factor` 1 with its bag and the Foxglove live view on, a
WebSocket client subscribed to every channel (bench/node.py's). Every /clock message is
stamped with the wall clock on arrival; from the first at or after --from-s of simulated
time to the run's end: the real-time factor over the whole span and over each WINDOW_S of
wall time (the smallest, and how many fall below 0.98), the largest lag behind real time
that built up, the node's CPU time per wall second, and the net's sleeps and wakes (from
the bag's result). The truss-only step of the same process (bench/towing.py's) beside.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'test'))
sys.path.insert(0, str(ROOT / 'bench'))
from node import _cpu_s, _free_port, _sim, _watch  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from towing import truss_only_ns  # noqa: E402

from tethernet_ros.logs.tools import info  # noqa: E402

from ros_harness import NODE, Client, NodeProcess, fresh_domain_id  # noqa: E402

MISSION = ROOT / 'config' / 'default.yaml'
WINDOW_S = 10.0  # wall seconds of each window's factor
HELD = 0.98      # a window holds real time within 2 %


def windows(samples: list[tuple[float, float]], span_s: float) -> list[float]:
    """Simulated s per wall s over consecutive spans of span_s wall seconds of
    (wall, sim) samples (the last, partial span left out)."""
    out, start = [], 0
    for i, (wall, _) in enumerate(samples):
        if wall - samples[start][0] >= span_s:
            out.append((samples[i][1] - samples[start][1]) / (wall - samples[start][0]))
            start = i
    return out


def fly(args) -> dict:
    domain, logs, port = fresh_domain_id(), tempfile.mkdtemp(prefix='node_tow_'), _free_port()
    proc = NodeProcess(MISSION, f'net.subdivisions:={args.subdivisions}',
                       'node.real_time_factor:=1.0', f'log.directory:={logs}',
                       f'live.foxglove_port:={port}', *args.set, domain_id=domain)
    client = Client(domain)
    samples: list[tuple[float, float]] = []
    arrived = threading.Condition()

    def on_clock(msg) -> None:
        with arrived:
            samples.append((time.perf_counter(), _sim(msg)))
            arrived.notify_all()
    stop, received = threading.Event(), []
    watcher = threading.Thread(target=_watch, args=(port, stop, received), daemon=True)
    watcher.start()
    output: list[str] = []  # the node's console, drained so its pipe never fills
    drain = threading.Thread(target=lambda: output.extend(proc.proc.stdout), daemon=True)
    drain.start()
    try:
        client.node.create_subscription(Clock, '/clock', on_clock, 1000)
        answer = client.call(Trigger, f'{NODE}/launch', timeout=300.0)  # a first start compiles
        if not answer.success:
            raise RuntimeError(f'launch refused: {answer.message}')
        with arrived:
            if not arrived.wait_for(lambda: samples and samples[-1][1] >= args.from_s,
                                    timeout=args.from_s * 100):
                raise TimeoutError(f'the node never reached {args.from_s} s of simulated time')
            cpu0 = _cpu_s(proc.proc.pid)
            first = len(samples) - 1
        end_s = args.duration - 0.05
        with arrived:  # the run's end, or a clock that stopped (a divergence, a fault)
            while samples[-1][1] < end_s:
                if not arrived.wait(timeout=60.0):
                    break
        cpu1 = _cpu_s(proc.proc.pid)
    finally:
        stop.set()
        client.close()
        proc.stop()
        watcher.join(timeout=10.0)
    tow = samples[first:]
    (w0, s0), (w1, s1) = tow[0], tow[-1]
    lag = [(w - w0) - (s - s0) for w, s in tow]
    factors = windows(tow, WINDOW_S)
    result = _bag_result(Path(logs))
    shutil.rmtree(logs)  # the bag (some 50 MB a run): only its result is kept
    return {'from_sim_s': s0, 'to_sim_s': s1, 'wall_s': w1 - w0,
            'real_time_factor': (s1 - s0) / (w1 - w0),
            'window_s': WINDOW_S, 'window_factors': factors,
            'smallest_window_factor': min(factors) if factors else None,
            'windows_below_0_98': sum(f < HELD for f in factors),
            'largest_lag_s': max(lag), 'cpu_s_per_wall_s': (cpu1 - cpu0) / (w1 - w0),
            'live_messages_received': len(received), 'node_warnings': [
                line.strip() for line in output if 'WARN' in line or 'ERROR' in line][-20:],
            'outcome': {k: (result.get('outcome') or {}).get(k) for k in (
                'result', 'net_asleep_share', 'net_sleeps', 'net_wakes',
                'residual_rate_deg_s')}}


def _bag_result(logs: Path) -> dict:
    """The result the node logged in its bag (empty if none)."""
    bags = sorted(p for p in logs.iterdir() if p.is_dir())
    return (info(bags[-1])['result'] or {}) if bags else {}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--subdivisions', type=int, default=4)
    p.add_argument('--from-s', type=float, default=30.0, help='simulated s the span starts')
    p.add_argument('--duration', type=float, default=180.0, help='solver.duration_s')
    p.add_argument('--set', action='append', default=[], metavar='KEY:=VALUE',
                   help='a node parameter (towing.net_model:=rigid is the default)')
    p.add_argument('--out', type=Path, default=ROOT / 'bench' / 'results' / 'node_tow.json')
    args = p.parse_args()
    if not any(s.startswith('towing.net_model:=') for s in args.set):
        args.set.append('towing.net_model:=rigid')
    args.set.append(f'solver.duration_s:={args.duration}')
    report = {'benchmark': 'node_tow', 'case': MISSION.name, 'subdivisions': args.subdivisions,
              'parameters': args.set, 'live_view': True,
              'truss_only_ns_per_element_step': truss_only_ns(),
              **fly(args), 'load_average_1min': os.getloadavg()[0]}
    args.out.write_text(json.dumps(report, indent=2) + '\n')
    print(json.dumps({k: v for k, v in report.items() if k != 'window_factors'}, indent=2))


if __name__ == '__main__':
    main()
