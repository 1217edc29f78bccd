"""Monte Carlo capture campaigns: seeded dispersions, runs on Dask, resumable results.

A campaign file is a params file (`tethernet_capture: ros__parameters: ...`, the nominal
mission) plus a `tethernet_campaign:` section::

    tethernet_campaign:
      runs: 200
      seed: 1
      dispersions:
        launch.block_mass_kg: {distribution: normal, sd: 0.004, per_block: true}
        launch.speed_mps: {distribution: normal, sd: 0.5, per_block: true}
        pointing_deg: {distribution: normal, sd: 0.3}
        target.spin_rate_deg_s: {distribution: uniform, min: 10.0, max: 20.0}

Every run draws its values from its own generator, seeded by (campaign seed, run index), so a
campaign gives the same results whatever the number of workers or the order they finish in,
and any run can be re-simulated alone (`run_one`). A normal draw is clipped to its `min` and
`max` and always to the key's allowed range (pointing: +-45 deg); every run's drawn config,
and each block's drawn mass and speed in it, must pass the checks of a single run before the
first run starts.
"""
from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from tethernet_ros.capture.outcome import SECURED
from tethernet_ros.config import (
    FIELDS,
    Config,
    ConfigError,
    dump_params_file,
    load_config,
    parse_yaml,
    read_text,
    validate_value,
)
from tethernet_ros.errors import ConfigWarning, InputError
from tethernet_ros.physics.model import N_BLOCKS

POINTING = 'pointing_deg'  # launcher pointing error: yaw and pitch, each drawn alike
POINTING_LIMIT_DEG = 45.0  # |yaw|, |pitch| at most this (a normal draw is clipped to it)
# the outcome keys of the towed phase a campaign summarises (distributions over the runs;
# a key no run's outcome has, such as net_asleep_share before a towing model, gives None)
DETUMBLE_KEYS = ('residual_rate_deg_s', 'axial_rate_deg_s', 'detumbled_s', 'closest_approach_m',
                 'net_asleep_share')
PER_BLOCK_KEYS = ('launch.block_mass_kg', 'launch.speed_mps')
SECTION = 'tethernet_campaign'
SECTION_KEYS = ('runs', 'seed', 'dispersions')
DISPERSION_FIELDS = ('distribution', 'sd', 'min', 'max', 'per_block')
MAX_RUNS = 1_000_000
MAX_SEED = 2**31 - 1
# A Dask task costs some 5 ms of the scheduler's and client's CPU (1-3 % of a 3 s run): up
# to MAX_BATCH runs share one, while every worker thread still gets TASKS_PER_THREAD tasks
MAX_BATCH = 4
TASKS_PER_THREAD = 4
# A local cluster's housekeeping, idle, takes 0.15 of the 2 cores the runs use: the workers'
# 10 ms stack sampler (the dashboard's profile), every server's 20 ms event-loop tick, the
# 100 ms memory and 500 ms system monitors; slowed as below, 0.03. The nanny still kills a
# worker over its memory limit, within a second.
QUIET_CLUSTER = {'distributed.worker.profile.enabled': False,
                 'distributed.admin.tick.interval': '1s',
                 'distributed.worker.memory.monitor-interval': '1s',
                 'distributed.admin.system-monitor.interval': '2s'}
INDICES = ('max_long_side_m', 'max_short_side_m', 'max_area_m2', 'deployment_distance_m',
           'time_of_max_area_s', 'shape_preserving_m')  # the deployment indices a row keeps


@dataclass(frozen=True)
class Dispersion:
    """How one key (or the pointing) is drawn: normal or uniform, clipped."""

    key: str
    distribution: str
    sd: float = 0.0
    low: float = -math.inf
    high: float = math.inf
    per_block: bool = False

    def draw(self, rng: np.random.Generator, nominal: float, size=None):
        """One value (or `size` values) about `nominal`."""
        if self.distribution == 'uniform':
            return rng.uniform(self.low, self.high, size)
        return np.clip(rng.normal(nominal, self.sd, size), self.low, self.high)


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign: nominal config, dispersions, runs and seed."""

    config: Config
    dispersions: tuple[Dispersion, ...]
    runs: int
    seed: int


def parse_spec(path: Path, *, runs: int | None = None, seed: int | None = None,
               overrides: list[str] = ()) -> CampaignSpec:
    """Read and validate a campaign file (with 'KEY=VALUE' `overrides` of its mission) and
    every run it draws; errors name the file, the key and what is allowed."""
    text = read_text(path, 'campaign file')
    cfg = load_config(path, overrides, text=text)
    body = parse_yaml(text, f'campaign file {path}').get(SECTION)
    if body is None:
        warnings.warn(f'{path}: no {SECTION} section: every run is the nominal mission, only '
                      'the stowed state varies', ConfigWarning, stacklevel=2)
    try:
        spec = _spec(body or {}, cfg, runs, seed)
    except ConfigError as exc:
        raise ConfigError(f'campaign file {path}: {exc}') from None
    _check_runs(spec, f'campaign file {path}')
    return spec


def _spec(body, cfg: Config, runs: int | None, seed: int | None) -> CampaignSpec:
    if not isinstance(body, dict):
        raise ConfigError(f'{SECTION} must be a mapping of {", ".join(SECTION_KEYS)}')
    unknown = sorted(set(body) - set(SECTION_KEYS))
    if unknown:
        raise ConfigError(f'{SECTION}: unknown key(s) {unknown}; allowed: '
                          f'{", ".join(SECTION_KEYS)}')
    raw = body.get('dispersions') or {}
    if not isinstance(raw, dict):
        raise ConfigError(f'{SECTION}.dispersions: expected a mapping of config keys (or '
                          f'{POINTING!r}) to {{distribution: normal|uniform, ...}}')
    dispersions = tuple(_dispersion(key, value, cfg) for key, value in raw.items())
    n = _integer(body.get('runs', 100) if runs is None else runs, f'{SECTION}.runs', 1,
                 MAX_RUNS)
    s = _integer(body.get('seed', 0) if seed is None else seed, f'{SECTION}.seed', 0, MAX_SEED)
    return CampaignSpec(config=cfg, dispersions=dispersions, runs=n, seed=s)


def _integer(value, where: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ConfigError(f'{where} = {value!r}: must be an integer in [{lo}, {hi}]')
    return value


def _number(raw: dict, name: str, where: str, default: float) -> float:
    value = raw.get(name, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        raise ConfigError(f'{where}.{name} = {value!r}: must be a number')
    return float(value)


def _dispersion(key: str, raw, cfg: Config) -> Dispersion:
    where = f'{SECTION}.dispersions.{key}'
    if key != POINTING and (key not in FIELDS or not isinstance(FIELDS[key].default, float)):
        raise ConfigError(f'{where}: not a numeric config key (or {POINTING!r})')
    if not isinstance(raw, dict):
        raise ConfigError(f'{where}: expected {{distribution: normal|uniform, ...}}')
    dist = raw.get('distribution')
    if dist not in ('normal', 'uniform'):
        raise ConfigError(f'{where}.distribution = {dist!r}: must be normal or uniform')
    unknown = set(raw) - set(DISPERSION_FIELDS)
    if unknown:
        raise ConfigError(f'{where}: unknown field(s) {sorted(unknown)}; allowed: '
                          f'{", ".join(DISPERSION_FIELDS)}')
    low, high = _number(raw, 'min', where, -math.inf), _number(raw, 'max', where, math.inf)
    sd = _number(raw, 'sd', where, 0.0)
    per_block = raw.get('per_block', False)
    if not isinstance(per_block, bool):
        raise ConfigError(f'{where}.per_block = {per_block!r}: must be true or false')
    if dist == 'normal' and not sd > 0:
        raise ConfigError(f'{where}.sd = {sd!r}: a normal dispersion needs sd > 0')
    if dist == 'uniform' and 'sd' in raw:
        raise ConfigError(f'{where}.sd: a uniform dispersion takes min and max, not sd')
    if dist == 'uniform' and not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise ConfigError(f'{where}: a uniform dispersion needs finite min < max')
    if low >= high:
        raise ConfigError(f'{where}: min = {low:g} must be below max = {high:g}')
    if key == POINTING:
        lo, hi, nominal = -POINTING_LIMIT_DEG, POINTING_LIMIT_DEG, 0.0
        for name, bound in (('min', low), ('max', high)):
            if math.isfinite(bound) and not lo <= bound <= hi:
                raise ConfigError(f'{where}.{name} = {bound:g}: allowed [{lo:g}, {hi:g}]')
    else:  # bounds must be valid values of the key
        for name, bound in (('min', low), ('max', high)):
            if math.isfinite(bound):
                try:
                    validate_value(key, bound)
                except ConfigError as exc:
                    raise ConfigError(f'{where}.{name}: {exc}') from None
        meta = FIELDS[key].metadata
        lo, hi, nominal = meta['lo'], meta['hi'], cfg.flat()[key]
    if dist == 'normal' and not low <= nominal <= high:
        raise ConfigError(f'{where}: the nominal value {nominal:g} lies outside '
                          f'[min, max] = [{low:g}, {high:g}]')
    if per_block and key not in PER_BLOCK_KEYS:
        raise ConfigError(f'{where}.per_block: only for {", ".join(PER_BLOCK_KEYS)}')
    # a normal draw stays within the key's allowed range (or the pointing limit)
    return Dispersion(key, dist, sd, max(low, lo), min(high, hi), per_block)


def _check_runs(spec: CampaignSpec, where: str) -> None:
    """Every run's drawn config must pass the checks of a single run (a wide pointing error
    can push the target offset out of range), and so must each block's own drawn mass and
    speed (a speed clipped to 0 never leaves the cabin): found here, before any run or file.
    A single run's rules on a block's mass and speed are ranges, so a run's smallest and
    largest draw of each are the ones to check."""
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', ConfigWarning)  # the nominal config has warned
        for index in range(spec.runs):
            params = draw(spec, index)
            block = None
            try:
                cfg = spec.config.replace(**params['overrides'])
                for key, values in params['blocks'].items():
                    for block in sorted({int(np.argmin(values)) + 1, int(np.argmax(values)) + 1}):
                        cfg.replace(**{key: values[block - 1]})
                    block = None
            except ConfigError as exc:
                which = '' if block is None else f'block {block}: '
                raise ConfigError(f'{where}: run {index} (seed {spec.seed}) draws an invalid '
                                  f'config: {which}{exc}; narrow {SECTION}.dispersions') from None


def draw(spec: CampaignSpec, index: int) -> dict:
    """Run `index`'s values: config overrides, per-block arrays, stowed-state seed."""
    rng = np.random.default_rng([spec.seed, index])
    cfg = spec.config
    flat = cfg.flat()
    overrides: dict = {}
    blocks: dict = {}
    for d in spec.dispersions:
        if d.key == POINTING:
            yaw, pitch = np.radians(d.draw(rng, 0.0, 2))
            reach = flat['target.distance_m']
            overrides['target.offset_y_m'] = flat['target.offset_y_m'] + reach * math.tan(yaw)
            overrides['target.offset_z_m'] = flat['target.offset_z_m'] + reach * math.tan(pitch)
        elif d.per_block:
            blocks[d.key] = [float(v) for v in d.draw(rng, flat[d.key], N_BLOCKS)]
        else:
            overrides[d.key] = float(d.draw(rng, flat[d.key]))
    return {'index': index, 'stowed_seed': int(rng.integers(2**31 - 1)),
            'overrides': overrides, 'blocks': blocks}


@lru_cache(maxsize=4)
def _nominal(config_yaml: str) -> Config:
    """The campaign's mission, parsed once per worker process (Config is immutable)."""
    return load_config(text=config_yaml)


def run_one(config_yaml: str, params: dict) -> dict:
    """One campaign run (picklable: runs on a Dask worker). Returns its result row."""
    from tethernet_ros.capture.simulation import campaign_run
    cfg = _nominal(config_yaml).replace(**params['overrides'])
    blocks = params['blocks']
    indices, outcome = campaign_run(cfg, seed=params['stowed_seed'],
                                    block_mass_kg=blocks.get('launch.block_mass_kg'),
                                    block_speed_mps=blocks.get('launch.speed_mps'))
    return {**params, 'indices': {k: indices[k] for k in INDICES}, 'outcome': outcome}


def run_batch(config_yaml: str, batch: list[dict]) -> list[dict]:
    """Consecutive runs in one Dask task (less scheduling per run): their rows, in order."""
    return [run_one(config_yaml, params) for params in batch]


def batch_size(runs: int, threads: int) -> int:
    """Runs per task: up to MAX_BATCH, while every worker thread still gets at least
    TASKS_PER_THREAD tasks (the cluster stays balanced to the end)."""
    return max(1, min(MAX_BATCH, runs // (TASKS_PER_THREAD * max(threads, 1))))


def completed(path: Path) -> dict[int, dict]:
    """Rows already in a results file, by run index (a cut last line is ignored)."""
    rows = {}
    if path.exists():
        for number, line in enumerate(path.read_text().splitlines(), start=1):
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            if not isinstance(row, dict) or not isinstance(row.get('index'), int):
                raise InputError(f'{path}, line {number}: not a campaign result (a JSON '
                                 'object with an integer "index")')
            rows[row['index']] = row
    return rows


def _drop_partial_line(path: Path) -> None:
    """A run killed mid-write leaves a cut last line: drop it (that run runs again)."""
    if path.exists():
        data = path.read_bytes()
        if data and not data.endswith(b'\n'):
            path.write_bytes(data[:data.rfind(b'\n') + 1])


def _check_resumable(out: Path, spec: CampaignSpec, done: dict[int, dict]) -> None:
    """A directory being resumed must hold this campaign: same config, same draws."""
    params = out / 'campaign_params.yaml'
    same_config = not params.exists() or params.read_text() == dump_params_file(spec.config)
    for index, row in sorted(done.items()):
        drawn = draw(spec, index)
        if not same_config or any(row.get(k) != drawn[k] for k in
                                  ('overrides', 'blocks', 'stowed_seed')):
            what = 'config' if not same_config else f'run {index}'
            raise InputError(f'{out}: holds results of another campaign (its {what} differs '
                             'from this one); choose another output directory')


@contextmanager
def _dask(workers: int | None, scheduler: str | None) -> Iterator:
    """A client of the cluster at `scheduler`, or of a local cluster on 127.0.0.1."""
    from dask.distributed import Client
    if scheduler is not None:
        try:
            client = Client(scheduler)
        except (OSError, TimeoutError) as exc:
            raise InputError(f'Dask scheduler {scheduler}: no answer ({exc})') from None
        with client:
            yield client
        return
    with local_cluster(workers or os.cpu_count() or 1) as cluster, Client(cluster) as client:
        yield client


@contextmanager
def local_cluster(workers: int) -> Iterator:
    """A LocalCluster of `workers` single-threaded worker processes on 127.0.0.1, its
    periodic housekeeping slowed (QUIET_CLUSTER): it shares the cores with the runs."""
    import dask
    from dask.distributed import LocalCluster
    with dask.config.set(QUIET_CLUSTER), LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, host='127.0.0.1',
            dashboard_address='127.0.0.1:0', silence_logs=40) as cluster:
        yield cluster


def run_campaign(spec: CampaignSpec, out: Path, *, workers: int | None = None,
                 scheduler: str | None = None,
                 progress: Callable[[int, int], None] | None = None) -> dict:
    """Run every missing run on Dask, appending each result as it lands; then summarise.
    The output directory is checked, and the cluster reached, before anything is written."""
    results = out / 'results.jsonl'
    done = completed(results)
    _check_resumable(out, spec, done)
    todo = [draw(spec, i) for i in range(spec.runs) if i not in done]
    config_yaml = dump_params_file(spec.config)
    with _dask(workers, scheduler) if todo else nullcontext() as client:
        out.mkdir(parents=True, exist_ok=True)
        _drop_partial_line(results)
        (out / 'campaign_params.yaml').write_text(config_yaml)
        if progress is not None:
            progress(len(done), spec.runs)
        if todo:
            size = batch_size(len(todo), sum(client.nthreads().values()))
            batches = [todo[k:k + size] for k in range(0, len(todo), size)]
            futures = client.map(run_batch, [config_yaml] * len(batches), batches, pure=False)
            from dask.distributed import as_completed
            count = len(done)
            with results.open('a') as fh:
                for future in as_completed(futures):
                    rows = future.result()
                    fh.write(''.join(json.dumps(row) + '\n' for row in rows))
                    fh.flush()
                    os.fsync(fh.fileno())
                    count += len(rows)
                    if progress is not None:
                        progress(count, spec.runs)
    rows = [r for i, r in sorted(completed(results).items()) if i < spec.runs]
    report = summarise(rows)
    (out / 'campaign.json').write_text(json.dumps(report, indent=2))
    return report


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def summarise(rows: list[dict]) -> dict:
    """Capture probability (the fraction of runs `secured`: closed around the body and held
    to the end, no wing strike) with its Wilson interval, outcomes, index statistics and the
    towed phase (`towed_phase`)."""
    from tethernet_ros.capture.statistics import value_stats as _stats
    n = len(rows)
    results = [((r['outcome'] or {}).get('result') or 'no target') for r in rows]
    secured = sum(res == SECURED for res in results)
    breakdown = {res: results.count(res) for res in sorted(set(results))}
    indices = {k: _stats([r['indices'][k] for r in rows])
               for k in ('max_long_side_m', 'max_short_side_m', 'max_area_m2',
                         'deployment_distance_m')}
    failed = [{'index': r['index'], 'result': res, 'overrides': r['overrides'],
               'blocks': r['blocks'], 'stowed_seed': r['stowed_seed']}
              for r, res in zip(rows, results) if res != SECURED]
    lo, hi = wilson(secured, n)
    return {'runs': n, 'secured': secured, 'capture_probability': secured / n if n else 0.0,
            'capture_probability_95ci': [lo, hi], 'outcomes': breakdown, 'indices': indices,
            'detumble': towed_phase(rows), 'failed_runs': failed}


def towed_phase(rows: list[dict]) -> dict:
    """The towed phase over all the runs: the distribution (`distribution_stats`, None where
    no run has a value) of each of DETUMBLE_KEYS; the runs detumbled (`detumbled_s` set),
    their fraction with its Wilson interval; the runs whose chaser came closer to the target
    than chaser.safe_distance_m."""
    from tethernet_ros.capture.statistics import distribution_stats
    n = len(rows)
    outcomes = [r.get('outcome') or {} for r in rows]
    out = {k: distribution_stats([o.get(k) for o in outcomes]) for k in DETUMBLE_KEYS}
    detumbled = sum(o.get('detumbled_s') is not None for o in outcomes)
    out.update(detumbled_runs=detumbled, detumbled_fraction=detumbled / n if n else 0.0,
               detumbled_fraction_95ci=list(wilson(detumbled, n)),
               unsafe_approach_runs=sum(bool(o.get('closest_approach_unsafe'))
                                        for o in outcomes))
    return out
