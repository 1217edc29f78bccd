"""Statistics of seeded ensembles: every number of the members' summaries."""
from __future__ import annotations

import numpy as np


def value_stats(values: list[float]) -> dict[str, float] | None:
    """{mean, sd, min, max, count} of the values that are not None (None if there are none)."""
    arr = np.array([v for v in values if v is not None], float)
    if arr.size == 0:
        return None
    return {'mean': float(arr.mean()), 'sd': float(arr.std(ddof=1)) if arr.size > 1 else 0.0,
            'min': float(arr.min()), 'max': float(arr.max()), 'count': int(arr.size)}


def distribution_stats(values: list[float]) -> dict[str, float] | None:
    """value_stats with the median and the 10th and 90th percentiles (p10, p90; linear
    interpolation between the sorted values)."""
    stats = value_stats(values)
    if stats is None:
        return None
    arr = np.array([v for v in values if v is not None], float)
    p10, median, p90 = np.percentile(arr, [10.0, 50.0, 90.0])
    return {**stats, 'median': float(median), 'p10': float(p10), 'p90': float(p90)}


def _outcome_stats(outcomes: list[dict]) -> dict:
    """Counts of each result, fractions of the flags, statistics of the numbers (not of
    the series: lists, and dicts such as momentum_shares, None in a run without them)."""
    out: dict = {'results': {}}
    for o in outcomes:
        out['results'][o['result']] = out['results'].get(o['result'], 0) + 1
    for key, value in outcomes[0].items():
        if isinstance(value, bool):
            out[key + '_fraction'] = sum(o[key] for o in outcomes) / len(outcomes)
        elif key != 'result' and not any(isinstance(o[key], (list, dict)) for o in outcomes):
            out[key] = value_stats([o[key] for o in outcomes])
    return out


def ensemble_summary(summaries: list[dict]) -> dict:
    """Statistics {mean, sd, min, max, count} of every numeric key over the members."""
    out: dict = {'ensemble': len(summaries), 'seeds': [s['seed'] for s in summaries]}
    first = summaries[0]
    for key, value in first.items():
        if key == 'seed':
            continue
        if key == 'outcome':
            out[key] = _outcome_stats([s[key] for s in summaries])
            continue
        if key == 'shape_preserving_m':
            pairs = [s[key] for s in summaries]
            out[key] = [value_stats([p[0] if p else None for p in pairs]),
                        value_stats([p[1] if p else None for p in pairs])] \
                if any(pairs) else None
        elif isinstance(value, dict):
            out[key] = {k: value_stats([s[key][k] for s in summaries]) for k in value}
        elif isinstance(value, list):
            out[key] = [value_stats([s[key][i] for s in summaries]) for i in range(len(value))]
        elif isinstance(value, (int, float)) or value is None:
            out[key] = value_stats([s[key] for s in summaries])
    return out
