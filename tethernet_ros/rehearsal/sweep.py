"""`tethernet sweep`: a grid over config keys; deployment, capture, recoil and pressure per point.

The paper's Tables 4 and 5 (block mass, launch speed) as Markdown and CSV, with overlaid
curves like its Figs. 17 and 19; with a target, the capture probability at each point (the
fraction of its seeded runs `secured`, with the Wilson interval) and its plot.
"""
from __future__ import annotations

import csv
import itertools
import json
from pathlib import Path

from tethernet_ros.capture.outcome import SECURED
from tethernet_ros.config import FIELDS, Config, ConfigError, parse_override, validate_value
from tethernet_ros.rehearsal.ballistics import summary as ballistics_summary
from tethernet_ros.rehearsal.campaign import wilson

COLUMNS = ('max_long_side_m', 'max_short_side_m', 'max_area_m2', 'deployment_distance_m')
NOT_SWEPT = ('run.', 'node.', 'log.')  # the seed and ensemble have options; the rest is unused
USED_ONLY_WITH = {'closing.delay_s': ('closing.trigger', 'delay'),
                  'closing.trigger_blocks': ('closing.trigger', 'blocks')}


def parse_vary(texts: list[str], cfg: Config | None = None) -> list[tuple[str, list]]:
    """'KEY=V1,V2,...' (or 'KEY=[V1, V2]') -> [(key, validated values)]; errors name --vary.
    With the swept `cfg`, a key its other settings make inert (closing.delay_s without the
    delay trigger) is refused."""
    flat = (cfg or Config()).flat()
    axes = []
    for text in texts:
        key, raw = parse_override(text, '--vary')
        values = raw if isinstance(raw, list) else [] if raw is None else str(raw).split(',')
        values = [parse_override(f'{key}={v}', '--vary')[1] if isinstance(v, str) else v
                  for v in values]
        if not values:
            raise ConfigError(f'--vary {text!r}: give at least one value')
        if key.startswith(NOT_SWEPT) or key in FIELDS and isinstance(FIELDS[key].default, str):
            raise ConfigError(f'--vary {text!r}: {key} cannot be swept (allowed: the net, '
                              'launch, launcher, solver, contact, target, capture and '
                              'environment keys; --seed and --ensemble set the runs)')
        if key in USED_ONLY_WITH:
            needs, value = USED_ONLY_WITH[key]
            if needs not in (k for k, _ in axes) and flat[needs] != value:
                raise ConfigError(f'--vary {text!r}: {key} is used only with {needs}={value} '
                                  f'(this config has {needs}={flat[needs]}); add --set '
                                  f'{needs}={value}')
        if key in (k for k, _ in axes):
            raise ConfigError(f'--vary {text!r}: {key} is already varied')
        try:
            values = [validate_value(key, v) for v in values]
        except ConfigError as exc:
            raise ConfigError(f'--vary {text!r}: {exc}') from None
        axes.append((key, values))
    return axes


def grid(cfg: Config, axes: list[tuple[str, list]]) -> list[tuple[tuple, Config]]:
    """Every point of the grid with its config, each validated before any run."""
    keys = [k for k, _ in axes]
    points = []
    for point in itertools.product(*[v for _, v in axes]):
        where = ', '.join(f'{k}={v}' for k, v in zip(keys, point))
        try:
            points.append((point, cfg.replace(**dict(zip(keys, point)))))
        except ConfigError as exc:
            raise ConfigError(f'sweep point {where}: {exc}') from None
    return points


def run_sweep(cfg: Config, axes: list[tuple[str, list]], *, ensemble: int, seed: int,
              out: Path | None = None, progress=None) -> list[dict]:
    """Ensemble indices and launcher figures at every grid point; tables to `out`."""
    from tethernet_ros.capture.simulation import ensemble_seeds, simulate
    from tethernet_ros.capture.statistics import ensemble_summary
    rows, curves = [], []
    keys = [k for k, _ in axes]
    for point, point_cfg in grid(cfg, axes):
        results = [simulate(point_cfg, seed=s) for s in ensemble_seeds(seed, ensemble)]
        stats = ensemble_summary([r.summary() for r in results])
        launcher, _ = ballistics_summary(point_cfg)
        row = {**dict(zip(keys, point)),
               **{k: stats[k]['mean'] for k in COLUMNS},
               **{f'{k}_sd': stats[k]['sd'] for k in COLUMNS},
               'shape_preserving_m': [s['mean'] for s in stats['shape_preserving_m']]
               if stats['shape_preserving_m'] else None,
               'peak_pressure_mpa': launcher['peak_pressure_mpa'],
               'recoil_impulse_total_ns': launcher['recoil_impulse_total_ns'],
               'propellant_mass_g': launcher['propellant_mass_g']}
        if 'outcome' in stats:
            secured = stats['outcome']['results'].get(SECURED, 0)
            row['capture_probability'] = secured / ensemble
            row['capture_probability_95ci'] = list(wilson(secured, ensemble))
            row['outcomes'] = stats['outcome']['results']
            for key in ('closing_start_s', 'closed_s', 'residual_rate_deg_s',
                        'axial_rate_deg_s', 'detumbled_s',
                        'closest_approach_m'):  # means over the runs that have it
                row[key] = (stats['outcome'].get(key) or {}).get('mean')
            if 'closest_approach_unsafe_fraction' in stats['outcome']:
                row['closest_approach_unsafe_fraction'] = stats['outcome'][
                    'closest_approach_unsafe_fraction']
        rows.append(row)
        curves.append((', '.join(f'{k}={v}' for k, v in zip(keys, point)), results[0]))
        if progress is not None:
            progress(1)
    if out is not None:
        write_tables(rows, out)
        from tethernet_ros.plots.figures import sweep_curves
        sweep_curves(curves, cfg, out / 'sweep_curves.png')
        if 'capture_probability' in rows[0]:
            from tethernet_ros.plots.figures import capture_probability
            capture_probability(rows, keys, out / 'capture_probability.png')
    return rows


def write_tables(rows: list[dict], out: Path) -> None:
    """sweep.json, sweep.csv and sweep.md of the rows."""
    out.mkdir(parents=True, exist_ok=True)
    (out / 'sweep.json').write_text(json.dumps(rows, indent=2))
    names = list(rows[0])
    with (out / 'sweep.csv').open('w', newline='') as fh:
        writer = csv.DictWriter(fh, fieldnames=names)
        writer.writeheader()
        writer.writerows(rows)
    (out / 'sweep.md').write_text(markdown_table(rows))


def markdown_table(rows: list[dict]) -> str:
    """The rows as a Markdown table (means +- sd)."""
    names = [n for n in rows[0] if not n.endswith('_sd')]
    lines = ['| ' + ' | '.join(names) + ' |', '|' + '---|' * len(names)]
    for row in rows:
        cells = []
        for n in names:
            value = row[n]
            if n in COLUMNS:
                cells.append(f"{value:.2f} +- {row[n + '_sd']:.2f}")
            elif isinstance(value, float):
                cells.append(f'{value:.4g}')
            elif isinstance(value, list):
                digits = 2 if n == 'capture_probability_95ci' else 1
                cells.append(' to '.join(f'{v:.{digits}f}' for v in value))
            elif isinstance(value, dict):
                cells.append(', '.join(f'{k} {v}' for k, v in value.items()))
            else:
                cells.append(str(value))
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'
