"""Lockstep benchmark: prints one JSON object. Run: python bench/lockstep.py

The default mission in lockstep (node.lockstep), stepped from a second process over DDS, one
control period per `~/step` call (then 10 per call), from launch through the closing and
into the towing (STEPS periods): the median wall time of a call, against the solver alone
advancing the same periods of the same run in-process (CaptureRun.advance, the reference of
the same run of this script). Their difference is the ROS overhead of a period: the
service round trip, and building, publishing and logging that period's messages.
"""
from __future__ import annotations

import json
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'test'))
from std_srvs.srv import Trigger  # noqa: E402

from tethernet_ros.capture.run import CaptureRun  # noqa: E402
from tethernet_ros.config import load_config  # noqa: E402
from tethernet_ros.interface import LAUNCH, RESET, STEP, resolved  # noqa: E402
from tethernet_ros.physics import kernels  # noqa: E402

from ros_harness import Client, NodeProcess, fresh_domain_id  # noqa: E402

MISSION = ROOT / 'config' / 'default.yaml'
STEPS = 800  # periods: 8.3 s of the default mission


def solver_only(periods_per_call: int) -> list[float]:
    """Wall time (s) of each CaptureRun.advance of `periods_per_call` periods."""
    run = CaptureRun(load_config(MISSION))
    run.launch()
    out = []
    for _ in range(STEPS // periods_per_call):
        t0 = time.perf_counter()
        run.advance(run.stride * periods_per_call)
        out.append(time.perf_counter() - t0)
    return out


def over_dds(periods_per_call: int) -> list[float]:
    """Wall time (s) of each `~/step` call answered, `periods_per_call` periods each."""
    domain = fresh_domain_id()
    logs = tempfile.mkdtemp(prefix='tethernet_bench_lockstep_')
    node = NodeProcess(MISSION, f'log.directory:={logs}', 'node.lockstep:=true',
                       f'node.step_periods:={periods_per_call}', domain_id=domain)
    client = Client(domain)
    try:
        client.call(Trigger, resolved(RESET), timeout=60.0)
        assert client.call(Trigger, resolved(LAUNCH)).success
        step = client.node.create_client(Trigger, resolved(STEP))  # one client, as a
        assert step.wait_for_service(timeout_sec=30.0)          # controller holds it
        out = []
        for _ in range(STEPS // periods_per_call):
            done = threading.Event()
            t0 = time.perf_counter()
            future = step.call_async(Trigger.Request())
            future.add_done_callback(lambda _, done=done: done.set())
            assert done.wait(30.0) and future.result().success
            out.append(time.perf_counter() - t0)
        return out
    finally:
        client.close()
        node.stop()


def main() -> None:
    kernels.warm_up()
    rows = []
    for per_call in (1, 10):
        ref, dds = solver_only(per_call), over_dds(per_call)
        rows.append({'periods_per_call': per_call,
                     'solver_only_median_ms': round(1e3 * statistics.median(ref), 3),
                     'lockstep_call_median_ms': round(1e3 * statistics.median(dds), 3),
                     'overhead_per_period_ms': round(
                         1e3 * (statistics.median(dds) - statistics.median(ref)) / per_call, 3),
                     'solver_only_total_s': round(sum(ref), 3),
                     'lockstep_total_s': round(sum(dds), 3)})
    print(json.dumps({'benchmark': 'lockstep', 'mission': 'config/default.yaml',
                      'periods': STEPS, 'rows': rows}, indent=2))


if __name__ == '__main__':
    main()
