"""The `tethernet` command line. User errors print one line and exit 2, never a traceback."""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from tqdm import tqdm

from tethernet_ros import __version__
from tethernet_ros.cli.inputs import (
    config_warnings_as_lines,
    int_in,
    log_file,
    output_dir,
    output_file,
)
from tethernet_ros.config import FIELDS, load_config
from tethernet_ros.errors import (
    ConfigError,
    DivergenceError,
    InputError,
    ModelError,
    TethernetError,
)
from tethernet_ros.reference import PAPER_BASELINE

EXIT_USAGE = 2
EXIT_DIVERGED = 3
DEFAULT_PORT = 9876
# `simulate --out`: the frames a run keeps for its figures (simulate_run's keep): the first
# 1024 (10.7 s of the default mission at subdivisions 1: the deployment, the wrap, the
# closing) each, then 1024 evenly thinned
FIGURE_FRAMES = 2048
SCHEDULER = re.compile(r'^((tcp|tls|ws|wss|ucx)://)?[^\s/:]+:\d{1,5}$')


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (the usage is one --help away)."""

    def error(self, message):
        self.exit(EXIT_USAGE, f'{self.prog}: error: {message} (see {self.prog} --help)\n')


def _range(key: str):
    """An argparse type for an integer option bound like the config key `key`."""
    meta = FIELDS[key].metadata
    return int_in(meta['lo'], meta['hi'])


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog='tethernet', description=__doc__)
    p.add_argument('--version', action='version', version=f'tethernet_ros {__version__}')
    sub = p.add_subparsers(dest='command', required=True)
    sim = sub.add_parser('simulate', help='run a deployment and print its indices')
    sim.add_argument('--config', type=Path, help='ROS 2 params file (default: built-in defaults)')
    sim.add_argument('--set', dest='overrides', action='append', default=[], metavar='KEY=VALUE',
                     help='override a config key, e.g. --set launch.speed_mps=20 (repeatable)')
    sim.add_argument('--ensemble', type=int, help='number of seeded runs (run.ensemble)')
    sim.add_argument('--seed', type=int, help='base seed (run.seed)')
    sim.add_argument('--out', type=Path,
                     help='write CSV time series (every record instant, as the run goes) and '
                     f'PNG figures here; the figures draw at most {FIGURE_FRAMES + 1} frames '
                     f'(every one of the first {FIGURE_FRAMES // 2}, then evenly thinned, and '
                     'the last), so a long run keeps its memory flat (docs/logs.md, "Plots")')
    sim.add_argument('--json', action='store_true', help='print one JSON object on stdout')
    sim.add_argument('--mcap', type=Path, metavar='BAG_DIR',
                     help='also log the run as a rosbag2 bag, written as the run goes: the '
                     'directory to create (BAG_DIR/BAG_DIR_0.mcap, split into BAG_DIR_1.mcap, '
                     '... by log.max_bag_duration_s or log.max_bag_size_mb, + metadata.yaml)')
    sim.add_argument('--from-log', type=Path, metavar='LOG',
                     help='re-simulate the run recorded in this log (bag directory or .mcap; '
                     'its config and seed)')
    log = sub.add_parser('log', help='inspect or repair run logs').add_subparsers(
        dest='log_command', required=True, metavar='{info,recover}')
    info = log.add_parser('info', help='topics, counts, duration, config and result')
    info.add_argument('path', type=Path)
    info.add_argument('--json', action='store_true')
    rec = log.add_parser('recover', help='rewrite a truncated log into a valid, indexed one')
    rec.add_argument('broken', type=Path, help='bag directory or .mcap file (left as it is)')
    rec.add_argument('fixed', type=Path, help='the bag directory to create')
    rep = sub.add_parser('replay', help='convert a run log into a rerun recording')
    rep.add_argument('path', type=Path)
    view = rep.add_mutually_exclusive_group()
    view.add_argument('--save', type=Path, metavar='OUT.rrd', help='write a .rrd file')
    view.add_argument('--spawn', action='store_true', help='open a local rerun viewer')
    view.add_argument('--serve', action='store_true',
                      help='serve it on 127.0.0.1 (gRPC, port --port) for a viewer to connect')
    rep.add_argument('--port', type=int_in(1, 65535),
                     help=f'port of --serve (default {DEFAULT_PORT})')
    plot = sub.add_parser('plot', help='Fig. 15 panels and Fig. 14 snapshots of a run log')
    plot.add_argument('path', type=Path)
    plot.add_argument('--out', type=Path, required=True)
    bal = sub.add_parser('ballistics', help='launcher interior ballistics and recoil (eq. 20, 22)')
    bal.add_argument('--config', type=Path, help='ROS 2 params file (default: built-in)')
    bal.add_argument('--set', dest='overrides', action='append', default=[], metavar='KEY=VALUE')
    bal.add_argument('--json', action='store_true')
    bal.add_argument('--out', type=Path, help='write the pressure curve PNG here')
    sw = sub.add_parser('sweep', help='a grid over config keys (the paper\'s Tables 4 and 5)')
    sw.add_argument('--config', type=Path)
    sw.add_argument('--set', dest='overrides', action='append', default=[], metavar='KEY=VALUE')
    sw.add_argument('--vary', action='append', required=True, metavar='KEY=V1,V2,...')
    sw.add_argument('--ensemble', type=_range('run.ensemble'), default=4)
    sw.add_argument('--seed', type=_range('run.seed'), default=0)
    sw.add_argument('--out', type=Path, default=Path('sweep'))
    sw.add_argument('--json', action='store_true')
    cam = sub.add_parser('campaign', help='a Monte Carlo capture campaign on Dask')
    cam.add_argument('--config', type=Path, required=True,
                     help='params file with a tethernet_campaign section (dispersions)')
    cam.add_argument('--set', dest='overrides', action='append', default=[], metavar='KEY=VALUE',
                     help="override a key of the campaign's mission (e.g. solver.duration_s=3)")
    cam.add_argument('--runs', type=int_in(1, 1_000_000))
    cam.add_argument('--seed', type=_range('run.seed'))
    cam.add_argument('--out', type=Path, default=Path('campaign'))
    cam.add_argument('--workers', type=int_in(1, 256), help='local workers (default: one per core)')
    cam.add_argument('--scheduler', metavar='tcp://HOST:PORT', help='use a running Dask cluster')
    cam.add_argument('--json', action='store_true')
    rep_ = sub.add_parser('report', help='Markdown and HTML report of a campaign/sweep dir')
    rep_.add_argument('directory', type=Path)
    mission = sub.add_parser('mission', help='the capture mission end to end: node, launch, '
                             'MCAP log, rerun recording, plots')
    mission.add_argument('--config', type=Path,
                         help='ROS 2 params file (default: the built-in mission defaults)')
    mission.add_argument('--set', dest='overrides', action='append', default=[],
                         metavar='KEY=VALUE')
    mission.add_argument('--out', type=Path, default=Path('out'))
    mission.add_argument('--foxglove', nargs='?', const=8765, type=_range('live.foxglove_port'),
                         metavar='PORT', help='serve the Foxglove live view on '
                         'ws://127.0.0.1:PORT (default 8765) while the run lasts')
    mission.add_argument('--json', action='store_true')
    return p


def _fmt(value) -> str:
    if isinstance(value, dict) and 'mean' in value:
        return f"{value['mean']:.4g} +- {value['sd']:.2g} [{value['min']:.4g}, {value['max']:.4g}]"
    if isinstance(value, dict):
        return ', '.join(f'{k} {_fmt(v)}' for k, v in value.items())
    if isinstance(value, float):
        return f'{value:.4g}'
    if isinstance(value, (list, tuple)):
        return ' to '.join(_fmt(v) for v in value)
    return str(value)


def _print_table(summary: dict) -> None:
    rows = ['max_long_side_m', 'max_short_side_m', 'max_area_m2', 'time_of_max_area_s',
            'deployment_distance_m', 'shape_preserving_m', 'min_area_after_max_m2',
            'rebound_time_s']
    print(f"{'index':24s} {'this run':46s} paper")
    for key in rows:
        print(f'{key:24s} {_fmt(summary.get(key)):46s} {_fmt(PAPER_BASELINE.get(key, "-"))}')
    for kind, peak in summary['fig9_tension_n'].items():
        print(f"{'tension ' + kind + ' (N)':24s} {_fmt(peak):46s} "
              f"{_fmt(PAPER_BASELINE['peak_tension_n'][kind])} (Fig. 9)")
        print(f"{'  at (s)':24s} {_fmt(summary['fig9_tension_time_s'][kind]):46s} 1.28-1.57")
        print(f"{'  largest sample (N)':24s} {_fmt(summary['peak_tension_n'][kind])} at "
              f"{_fmt(summary['peak_tension_time_s'][kind])} s")
    outcome = summary.get('outcome')
    if outcome and 'results' in outcome:
        print(f"{'capture outcomes':24s} {outcome['results']}")
    elif outcome:
        print(f"{'capture outcome':24s} {outcome['result']}: first contact "
              f"{_fmt(outcome['first_contact_s'])} s, wrapped at {_fmt(outcome['wrap_time_s'])} s, "
              f"wing strike {outcome['wing_strike']}, spin {outcome['spin_before_deg_s']:.2f} -> "
              f"{outcome['spin_after_deg_s']:.2f} deg/s, peak contact force "
              f"{outcome['peak_contact_force_n']:.0f} N")
        if 'closest_approach_m' in outcome:
            print(f"{'towed phase':24s} largest rate over the last 10 s "
                  f"{outcome['residual_rate_deg_s']:.2f} deg/s"
                  + (f" ({outcome['axial_rate_deg_s']:.2f} about the centre-to-bridle axis)"
                     if outcome['axial_rate_deg_s'] is not None else '') + ', '
                  + (f"detumbled at {outcome['detumbled_s']:.1f} s"
                     if outcome['detumbled_s'] is not None else 'not detumbled')
                  + f", closest approach "
                  f"{outcome['closest_approach_m']:.1f} m"
                  + (' (below chaser.safe_distance_m)' if outcome['closest_approach_unsafe']
                     else ''))
    mean = lambda v: v['mean'] if isinstance(v, dict) else v  # noqa: E731
    dt_ms, stable_ms = mean(summary['dt_s']) * 1e3, mean(summary['stable_dt_s']) * 1e3
    print(f"dt {dt_ms:.4g} ms (stable {stable_ms:.4g} ms), {mean(summary['elements']):.0f} "
          f"elements, {summary.get('ensemble', 1)} run(s), solver wall "
          f"{mean(summary['wall_s']):.3g} s per run")


def cmd_simulate(args) -> int:
    """`tethernet simulate`: one run or an ensemble; indices, files, log."""
    if args.out is not None:
        output_dir(args.out, '--out')
    if args.mcap is not None:
        from tethernet_ros.logs.bag import LogError, refuse_existing
        try:
            refuse_existing(args.mcap)  # a bag directory to create: before the run
        except LogError as exc:
            raise InputError(f'--mcap {exc}') from None
    overrides = list(args.overrides)
    if args.ensemble is not None:
        overrides.append(f'run.ensemble={args.ensemble}')
    if args.seed is not None:
        overrides.append(f'run.seed={args.seed}')
    if args.from_log is None:
        return _simulate(args, load_config(args.config, overrides))
    if args.config is not None:
        raise InputError('--from-log takes the config from the log: drop --config (--set, '
                         '--seed and --ensemble apply on top)')
    from tethernet_ros.config import dump_params_file
    from tethernet_ros.logs.tools import logged_config
    text = dump_params_file(_read_log(logged_config, log_file(args.from_log, '--from-log')))
    return _simulate(args, load_config(text=text, overrides=overrides))


def _simulate(args, cfg) -> int:
    from tethernet_ros.capture.run import CaptureRun
    from tethernet_ros.capture.simulation import ensemble_seeds, simulate_run
    from tethernet_ros.capture.statistics import ensemble_summary
    from tethernet_ros.capture.timeseries import TimeseriesCsv
    n = cfg.run.ensemble
    if args.mcap is not None and n > 1:
        raise ConfigError(f'--mcap logs one run: run.ensemble = {n}, use --ensemble 1')
    seeds = [cfg.run.seed] if n == 1 else ensemble_seeds(cfg.run.seed, n)
    from tethernet_ros.physics import kernels
    kernels.warm_up()  # compile or load the kernels before the clock starts
    keep = FIGURE_FRAMES if args.out is not None else 0  # the figures' frames, or the last
    results, log = [], None
    with tqdm(total=n * cfg.solver.duration_s, delay=1.0, file=sys.stderr, desc='simulate',
              leave=False, bar_format='{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} '
              'sim-s{postfix} [{elapsed}<{remaining}]') as bar:
        def progress(sim_s: float) -> None:  # the last record instant may pass duration_s
            bar.update(min(sim_s, bar.total - bar.n))
        for seed in seeds:
            run = CaptureRun(cfg, seed=seed)
            tables = [] if args.out is None else [
                TimeseriesCsv(args.out / f'timeseries_seed{run.seed}.csv', run.model)]
            try:
                if args.mcap is not None:
                    from tethernet_ros.ros.export import simulate_logged
                    result, log = simulate_logged(run, args.mcap, progress=progress,
                                                  keep=keep, on_block=tables)
                else:
                    result = simulate_run(run, progress=progress, keep=keep, on_block=tables)
            finally:
                for table in tables:
                    table.close()
            results.append(result)
        summaries = [r.summary() for r in results]
        summary = summaries[0] if n == 1 else ensemble_summary(summaries)
        if args.out is not None:
            bar.set_postfix_str('figures')
            from tethernet_ros.plots.figures import (
                capture_sequence,
                capture_snapshots,
                deployment_panels,
            )
            deployment_panels(results, args.out / 'fig15_deployment.png')
            capture_snapshots(results[0], args.out / 'fig14_snapshots.png')
            if results[0].outcome:
                capture_sequence(results[0], args.out / 'fig1_sequence.png')
            (args.out / 'summary.json').write_text(json.dumps(summary, indent=2))
    if log is not None:
        summary['mcap'] = {'path': str(log.path), 'files': len(log.files),
                           'messages': sum(log.counts.values()),
                           'bytes_per_sim_s': sum(f.stat().st_size for f in log.files)
                           / cfg.solver.duration_s}
    if args.json:
        print(json.dumps(summary))
    else:
        _print_table(summary)
        if args.mcap is not None:
            print(f"logged {summary['mcap']['messages']} messages to {args.mcap}")
        if args.out is not None:
            sequence = ', fig1_sequence.png' if results[0].outcome else ''
            print(f'wrote {args.out}/: fig15_deployment.png, fig14_snapshots.png{sequence}, '
                  'timeseries_seed*.csv, summary.json')
    return 0


def _read_log(read, path: Path, *args):
    """`read(path, *args)`, with the MCAP library's errors on a malformed file as LogError."""
    import struct

    from mcap.exceptions import McapError

    from tethernet_ros.logs.tools import LogError
    try:
        return read(path, *args)
    except (McapError, struct.error, EOFError, UnicodeDecodeError) as exc:
        raise LogError(f'{path}: not a readable MCAP log ({type(exc).__name__}: {exc}); '
                       'try `tethernet log recover`') from None


def cmd_replay(args) -> int:
    """`tethernet replay`: a run log as a rerun recording (file, viewer or server)."""
    log_file(args.path)
    if args.port is not None and not args.serve:
        raise InputError('--port applies to --serve only')
    save = args.save if args.save or args.spawn or args.serve else args.path.with_suffix('.rrd')
    if save is not None:
        output_file(save, '--save')
    from tethernet_ros.logs.replay import replay
    _read_log(lambda path: replay(path, save=save, spawn=args.spawn, serve=args.serve,
                                  port=args.port or DEFAULT_PORT), args.path)
    print(f'wrote {save}' if save else 'sent to the viewer')
    return 0


def cmd_plot(args) -> int:
    """`tethernet plot`: the Fig. 15 panels and Fig. 14 snapshots of a run log."""
    output_dir(args.out, '--out')
    log_file(args.path)
    from tethernet_ros.plots.from_log import plot_log
    for path in _read_log(plot_log, args.path, args.out):
        print(f'wrote {path}')
    return 0


def cmd_ballistics(args) -> int:
    """`tethernet ballistics`: propellant, pressure and recoil of the launch."""
    from tethernet_ros.rehearsal.ballistics import summary
    if args.out is not None:
        output_dir(args.out, '--out')
    cfg = load_config(args.config, args.overrides)
    result, shot = summary(cfg)
    if args.out is not None:
        from tethernet_ros.plots.figures import pressure_curve
        result['figure'] = str(pressure_curve(shot, cfg, args.out / 'pressure_curve.png'))
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f'{key:30s} {_fmt(value)}')
    return 0


def cmd_sweep(args) -> int:
    """`tethernet sweep`: a grid over config keys, every point checked first."""
    from tethernet_ros.rehearsal.sweep import grid, parse_vary, run_sweep
    output_dir(args.out, '--out')
    cfg = load_config(args.config, args.overrides)
    if any(o.strip().startswith('run.') for o in args.overrides):
        raise InputError('sweep: --set run.* has no effect here; use --seed and --ensemble')
    axes = parse_vary(args.vary, cfg)
    total = len(grid(cfg, axes))
    with tqdm(total=total, delay=1.0, file=sys.stderr, desc='sweep', unit='point') as bar:
        rows = run_sweep(cfg, axes, ensemble=args.ensemble, seed=args.seed, out=args.out,
                         progress=bar.update)
    if args.json:
        print(json.dumps(rows))
    else:
        print((args.out / 'sweep.md').read_text())
        print(f'wrote {args.out}/: sweep.md, sweep.csv, sweep.json, sweep_curves.png')
    return 0


def cmd_campaign(args) -> int:
    """`tethernet campaign`: a Monte Carlo campaign on Dask (resumable)."""
    from tethernet_ros.rehearsal.campaign import parse_spec, run_campaign
    output_dir(args.out, '--out')
    if args.scheduler is not None:
        if args.workers is not None:
            raise InputError('--workers starts a local cluster: drop it with --scheduler')
        if not SCHEDULER.match(args.scheduler):
            raise InputError(f'--scheduler {args.scheduler!r}: expected tcp://HOST:PORT')
    spec = parse_spec(args.config, runs=args.runs, seed=args.seed,
                      overrides=args.overrides)
    bars = []  # the bar starts once the cluster is up and the output checked

    def progress(done, total):
        if not bars:
            bars.append(tqdm(total=total, file=sys.stderr, desc='campaign', unit='run'))
        bars[0].n = done
        bars[0].refresh()
    try:
        report = run_campaign(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                              progress=progress)
    finally:
        for bar in bars:
            bar.close()
    if args.json:
        print(json.dumps(report))
    else:
        lo, hi = report['capture_probability_95ci']
        print(f"{report['runs']} runs: capture probability {report['capture_probability']:.3f} "
              f"(95 % CI {lo:.3f} to {hi:.3f}); outcomes {report['outcomes']}")
        print(f'wrote {args.out}/: results.jsonl, campaign.json')
    return 0


def cmd_report(args) -> int:
    """`tethernet report`: Markdown and HTML of a campaign or sweep directory."""
    from tethernet_ros.rehearsal.report import write_report
    for path in write_report(args.directory):
        print(f'wrote {path}')
    return 0


def cmd_mission(args) -> int:
    """`tethernet mission`: the capture mission end to end, through the node."""
    from tethernet_ros.rehearsal.mission import run_mission
    output_dir(args.out, '--out')
    overrides = args.overrides + ([f'live.foxglove_port={args.foxglove}']
                                  if args.foxglove is not None else [])
    cfg = load_config(args.config, overrides)
    duration_s = cfg.solver.duration_s
    with tqdm(total=duration_s, delay=1.0, file=sys.stderr, desc='mission', bar_format='{desc}: '
              '{percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} sim-s{postfix} [{elapsed}]') as bar:
        def progress(sim_time_s: float, what: str) -> None:
            bar.set_postfix_str(what, refresh=False)
            bar.update(min(sim_time_s, duration_s) - bar.n)
        report = run_mission(cfg, args.out, progress)
        bar.set_postfix_str('done')
    print(json.dumps(report) if args.json else _mission_text(report))
    return 0


def _mission_text(report: dict) -> str:
    lines = [f"capture outcome: {report['state']}"]
    out = report.get('outcome') or {}
    for key in ('first_contact_s', 'wrap_time_s', 'closing_start_s', 'closed_s', 'released_s',
                'wing_strike', 'capture_quality', 'spin_before_deg_s', 'spin_after_deg_s',
                'closing_peak_tension_n', 'tether_peak_tension_n', 'peak_contact_force_n',
                'residual_rate_deg_s', 'detumbled_s', 'closest_approach_m'):
        if key in out and out[key] is not None:
            lines.append(f'  {key:24s} {_fmt(out[key])}')
    lines.append('indices:')
    for key, value in report['indices'].items():
        lines.append(f'  {key:24s} {_fmt(value)}')
    lines.append('wrote:')
    lines += [f'  {p}' for p in report['files']]
    return '\n'.join(lines)


def cmd_log(args) -> int:
    """`tethernet log info|recover`: inspect or repair a run log."""
    from tethernet_ros.logs.tools import info, recover
    if args.log_command == 'recover':
        log_file(args.broken, 'BROKEN')
        output_file(args.fixed, 'FIXED', overwrite=False)
        print(f'{args.fixed}: {recover(args.broken, args.fixed)}')
        return 0
    report = _read_log(info, log_file(args.path))
    if args.json:
        print(json.dumps(report))
        return 0
    files = len(report['files'])
    where = report['path'] if files == 1 else f"{report['bag']} ({files} files)"
    print(f"{where}: {report['messages']} messages over {report['duration_s']:.3f} s "
          f"(from {report['source']}, tethernet_ros {report['package_version']})")
    for topic, t in report['topics'].items():
        print(f"  {topic:44s} {t['type']:40s} {t['messages']}")
    print('config: ' + ', '.join(f'{k}={v}' for k, v in report['config'].items()))
    result = report['result'] or {}
    outcome = result.get('outcome') or {'state': result.get('state')}
    print('result: ' + json.dumps(outcome))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run one command; bad input: one line on stderr and exit 2."""
    args = _parser().parse_args(argv)
    from tethernet_ros.logs.tools import LogError
    try:
        with config_warnings_as_lines('tethernet'):
            return {'simulate': cmd_simulate, 'log': cmd_log, 'replay': cmd_replay,
                    'plot': cmd_plot, 'mission': cmd_mission,
                    'ballistics': cmd_ballistics, 'sweep': cmd_sweep,
                    'campaign': cmd_campaign, 'report': cmd_report}[args.command](args)
    except (ConfigError, InputError, ModelError, LogError) as exc:
        print(f'tethernet: error: {exc}', file=sys.stderr)
        return EXIT_USAGE
    except DivergenceError as exc:
        print(f'tethernet: run diverged: {exc}', file=sys.stderr)
        return EXIT_DIVERGED
    except TethernetError as exc:
        print(f'tethernet: error: {exc}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
