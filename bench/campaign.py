"""Campaign benchmark: prints one JSON object. Run: python bench/campaign.py

Throughput of `run_campaign` (default mission with contact, base resolution) on 1 and 2
local Dask workers, the scaling efficiency, and the overhead per run outside the solver
(campaign wall time per run on one worker, less the same runs executed in-process).
"""
from __future__ import annotations

import json
import statistics
import tempfile
import time
from pathlib import Path

from tethernet_ros.config import dump_params_file
from tethernet_ros.rehearsal.campaign import draw, parse_spec, run_campaign, run_one

ROOT = Path(__file__).resolve().parent.parent
RUNS = 24
SHORT = ['solver.duration_s=3']  # 3 s runs (launch to wrap): a throughput, not an outcome


def main() -> None:
    spec = parse_spec(ROOT / 'config' / 'campaign.yaml', runs=RUNS, seed=3, overrides=SHORT)
    config_yaml = dump_params_file(spec.config)
    run_one(config_yaml, draw(spec, 0))  # warm the numba cache
    in_process = []
    for i in range(RUNS):
        t0 = time.perf_counter()
        run_one(config_yaml, draw(spec, i))
        in_process.append(time.perf_counter() - t0)
    from dask.distributed import LocalCluster
    rows = []
    for workers in (1, 2):
        # the cluster is started (and its workers warmed) outside the timed part
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          host='127.0.0.1', dashboard_address='127.0.0.1:0',
                          silence_logs=40) as cluster, tempfile.TemporaryDirectory() as tmp:
            warm = parse_spec(ROOT / 'config' / 'campaign.yaml', runs=workers, seed=99,
                              overrides=SHORT)
            run_campaign(warm, Path(tmp) / 'warm', scheduler=cluster.scheduler_address)
            t0 = time.perf_counter()
            run_campaign(spec, Path(tmp) / 'timed', scheduler=cluster.scheduler_address)
            wall = time.perf_counter() - t0
        rows.append({'workers': workers, 'runs': RUNS, 'wall_s': wall,
                     'runs_per_minute': RUNS / wall * 60})
    one, two = rows
    print(json.dumps({
        'benchmark': 'campaign', 'case': 'config/campaign.yaml (mission, contact, base)',
        'rows': rows,
        'scaling_efficiency_2_workers': two['runs_per_minute'] / (2 * one['runs_per_minute']),
        'in_process_s_per_run_median': statistics.median(in_process),
        'overhead_s_per_run': one['wall_s'] / RUNS - statistics.mean(in_process),
        'note': 'cluster start-up (1-3 s) excluded; overhead = scheduling, pickling, '
                'the results file'}, indent=2))


if __name__ == '__main__':
    main()
