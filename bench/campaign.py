"""Campaign benchmark: prints one JSON object. Run: python bench/campaign.py

Throughput of `run_campaign` (default mission with contact, base resolution) on 1 and 2
workers of the campaign's local Dask cluster, the scaling efficiency, the overhead per run
outside the solver (campaign wall time per run on one worker, less the same runs executed
in-process) and the CPU seconds per run of the main process and the workers (on the shared
2-core machine these show the cost of the machinery when the wall times are noisy).
"""
from __future__ import annotations

import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from tethernet_ros.config import dump_params_file
from tethernet_ros.rehearsal.campaign import (
    draw,
    local_cluster,
    parse_spec,
    run_campaign,
    run_one,
)

ROOT = Path(__file__).resolve().parent.parent
RUNS = 24
SHORT = ['solver.duration_s=3']  # 3 s runs (launch to wrap): a throughput, not an outcome


def main() -> None:
    spec = parse_spec(ROOT / 'config' / 'campaign.yaml', runs=RUNS, seed=3, overrides=SHORT)
    config_yaml = dump_params_file(spec.config)
    run_one(config_yaml, draw(spec, 0))  # warm the numba cache
    in_process, in_process_cpu = [], []
    for i in range(RUNS):
        t0, cpu0 = time.perf_counter(), time.process_time()
        run_one(config_yaml, draw(spec, i))
        in_process.append(time.perf_counter() - t0)
        in_process_cpu.append(time.process_time() - cpu0)
    import psutil
    from dask.distributed import Client
    rows = []
    for workers in (1, 2):
        # the campaign's own local cluster, started (and its workers warmed) outside the
        # timed part
        with local_cluster(workers) as cluster, tempfile.TemporaryDirectory() as tmp:
            with Client(cluster) as client:
                pids = client.run(os.getpid).values()
            procs = [psutil.Process()] + [psutil.Process(p) for p in pids]
            warm = parse_spec(ROOT / 'config' / 'campaign.yaml', runs=workers, seed=99,
                              overrides=SHORT)
            run_campaign(warm, Path(tmp) / 'warm', scheduler=cluster.scheduler_address)
            cpu0 = [_cpu_s(p) for p in procs]
            t0 = time.perf_counter()
            run_campaign(spec, Path(tmp) / 'timed', scheduler=cluster.scheduler_address)
            wall = time.perf_counter() - t0
            cpu = [_cpu_s(p) - c for p, c in zip(procs, cpu0)]
        rows.append({'workers': workers, 'runs': RUNS, 'wall_s': wall,
                     'runs_per_minute': RUNS / wall * 60,
                     'main_cpu_s_per_run': cpu[0] / RUNS,
                     'worker_cpu_s_per_run': sum(cpu[1:]) / RUNS})
    one, two = rows
    print(json.dumps({
        'benchmark': 'campaign', 'case': 'config/campaign.yaml (mission, contact, base)',
        'rows': rows,
        'scaling_efficiency_2_workers': two['runs_per_minute'] / (2 * one['runs_per_minute']),
        'in_process_s_per_run_median': statistics.median(in_process),
        'in_process_cpu_s_per_run_median': statistics.median(in_process_cpu),
        'overhead_s_per_run': one['wall_s'] / RUNS - statistics.mean(in_process),
        'note': 'cluster start-up (1-3 s) excluded; overhead = scheduling, pickling, '
                'the results file; main_cpu: the client, scheduler and nannies (one '
                'process), worker_cpu: the worker processes, all threads'}, indent=2))


def _cpu_s(process) -> float:
    times = process.cpu_times()
    return times.user + times.system


if __name__ == '__main__':
    main()
