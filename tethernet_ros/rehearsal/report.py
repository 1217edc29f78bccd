"""`tethernet report DIR`: Markdown and HTML from a campaign and/or sweep directory."""
from __future__ import annotations

import html
import json
from pathlib import Path

from tethernet_ros.errors import InputError
from tethernet_ros.rehearsal.campaign import DETUMBLE_KEYS, completed
from tethernet_ros.rehearsal.sweep import COLUMNS, markdown_table

CAMPAIGN_KEYS = ('runs', 'capture_probability', 'capture_probability_95ci', 'outcomes',
                 'indices', 'failed_runs')
SWEEP_KEYS = (*COLUMNS, *(f'{k}_sd' for k in COLUMNS), 'peak_pressure_mpa',
              'recoil_impulse_total_ns', 'propellant_mass_g')


def _json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f'{path}: cannot read ({exc})') from None
    except json.JSONDecodeError as exc:
        raise InputError(f'{path}: not valid JSON ({exc.msg} at line {exc.lineno})') from None


def _missing(row, keys) -> list[str]:
    return [k for k in keys if k not in row] if isinstance(row, dict) else list(keys)


def read_inputs(directory: Path) -> tuple[dict | None, list[dict], list[dict] | None]:
    """A campaign summary with its result rows, and/or sweep rows, checked: (summary, rows,
    sweep rows); InputError naming the file when the directory holds neither or a bad one."""
    if not directory.is_dir():
        what = 'no such directory' if not directory.exists() else 'not a directory'
        raise InputError(f'{directory}: {what}')
    campaign, sweep = directory / 'campaign.json', directory / 'sweep.json'
    if not campaign.exists() and not sweep.exists():
        raise InputError(f'{directory}: not a campaign or sweep directory (it has no '
                         'campaign.json or sweep.json)')
    report, rows, sweep_rows = None, [], None
    if campaign.exists():
        report = _json(campaign)
        missing = _missing(report, CAMPAIGN_KEYS)
        if missing:
            raise InputError(f'{campaign}: not a campaign summary (no {", ".join(missing)})')
        rows = list(completed(directory / 'results.jsonl').values())
        if any(_missing(r.get('indices'), ('max_area_m2',)) for r in rows):
            raise InputError(f'{directory / "results.jsonl"}: a row has no indices.max_area_m2')
    if sweep.exists():
        sweep_rows = _json(sweep)
        if not isinstance(sweep_rows, list) or not sweep_rows:
            raise InputError(f'{sweep}: not a sweep table (a non-empty list of rows)')
        for k, row in enumerate(sweep_rows):
            missing = _missing(row, SWEEP_KEYS)
            if missing:
                raise InputError(f'{sweep}: row {k} is not a sweep row (no '
                                 f'{", ".join(missing)})')
    return report, rows, sweep_rows


def write_report(directory: Path) -> list[Path]:
    """Write report.md and report.html into `directory`; their paths."""
    report, rows, sweep_rows = read_inputs(directory)
    from tethernet_ros.plots.figures import campaign_figure, trade_off
    parts = ['# tethernet campaign report', '']
    if report is not None:
        fig = campaign_figure(report, rows, directory / 'campaign.png')
        lo, hi = report['capture_probability_95ci']
        parts += ['## Monte Carlo capture campaign', '',
                  f"{report['runs']} runs: capture probability "
                  f"**{report['capture_probability']:.3f}** (95 % Wilson interval {lo:.3f} to "
                  f'{hi:.3f}).', '', '| outcome | runs |', '|---|---|']
        parts += [f'| {k} | {v} |' for k, v in report['outcomes'].items()]
        parts += ['', '| index | mean | sd | min | max |', '|---|---|---|---|---|']
        for key, s in report['indices'].items():
            if s:
                parts.append(f"| {key} | {s['mean']:.3f} | {s['sd']:.3f} | {s['min']:.3f} | "
                             f"{s['max']:.3f} |")
        detumble = report.get('detumble') or {}
        stats = {k: detumble.get(k) for k in DETUMBLE_KEYS}
        if any(stats.values()):
            parts += ['', '| towed phase | mean | sd | min | max | runs |',
                      '|---|---|---|---|---|---|']
            parts += [f"| {k} | {v['mean']:.3f} | {v['sd']:.3f} | {v['min']:.3f} | "
                      f"{v['max']:.3f} | {v['count']} |" for k, v in stats.items() if v]
            parts += ['', f"Detumbled: {detumble.get('detumbled_runs', 0)} of "
                      f"{report['runs']} runs; chaser closer than its safe distance: "
                      f"{detumble.get('unsafe_approach_runs', 0)}."]
        parts += ['', f'![campaign]({fig.name})', '', f"Runs not secured: "
                  f"{len(report['failed_runs'])} (parameters in campaign.json, `failed_runs`)."]
    if sweep_rows is not None:
        key = next(iter(sweep_rows[0]))
        fig = trade_off(sweep_rows, key, directory / 'trade_off.png')
        parts += ['', '## Parameter sweep', '', markdown_table(sweep_rows),
                  f'![trade-off]({fig.name})', '',
                  'Deployment quality against recoil and chamber pressure: more block mass or '
                  'launch speed opens the net wider but needs more propellant, a higher peak '
                  'chamber pressure and a larger recoil impulse on the spacecraft.']
        if (directory / 'sweep_curves.png').exists():
            parts += ['', '![curves](sweep_curves.png)']
    text = '\n'.join(parts) + '\n'
    md = directory / 'report.md'
    md.write_text(text)
    page = directory / 'report.html'
    page.write_text(_html(text))
    return [md, page]


def _html(markdown: str) -> str:
    """A small Markdown subset (headings, tables, images, paragraphs) as HTML."""
    out, table = [], False
    for line in markdown.splitlines():
        if line.startswith('|'):
            if set(line.replace('|', '').strip()) <= {'-'}:
                continue
            cells = [html.escape(c.strip()) for c in line.strip('|').split('|')]
            if not table:
                out.append('<table border="1" cellpadding="4">')
                table = True
            out.append('<tr>' + ''.join(f'<td>{c}</td>' for c in cells) + '</tr>')
            continue
        if table:
            out.append('</table>')
            table = False
        if line.startswith('#'):
            level = len(line) - len(line.lstrip('#'))
            out.append(f'<h{level}>{html.escape(line.lstrip("# "))}</h{level}>')
        elif line.startswith('!['):
            src = line[line.index('(') + 1:line.rindex(')')]
            out.append(f'<img src="{html.escape(src)}" style="max-width:100%">')
        elif line:
            out.append(f'<p>{html.escape(line).replace("**", "")}</p>')
    if table:
        out.append('</table>')
    return '<!doctype html><meta charset="utf-8"><title>tethernet report</title>\n' + '\n'.join(out)
