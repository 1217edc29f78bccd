"""The awake net's bridle on the body, and the fit of the asleep bridle's wander to it
(docs/model.md section 13; towing.bridle_wander_*).

The full model's default mission (180 s, subdivisions 1) for seeds outside the accuracy set
(16-21: the accuracy checks of bench/towing.py fly 0-15), recording at every record instant
from 5 s after the line closed the bridle's centroid in the target's frame, the pull's
direction there, the target's rate and the tether's tension. Over the instants where the
rate lies in BAND_DEG_S (where the rigid net's bias builds), the structure function of the
bridle's displacement perpendicular to the pull, D(lag) = <|db_perp|^2> / 2 per direction,
and the least-squares fit (in log D, every lag to 64 s, the best of STARTS) of the
noise-driven damped oscillator of physics/wander.py: D = 2 std^2 (1 - C(lag) / C(0)), C its
autocovariance. The speed (std omega0) is well determined; the spread and the period only
with the long lags, where D turns back (over lags to 40 s alone fits of 0.25 to 4 m are as
good). Beside it, what moves the bridle: its displacement against the tangential pull
(`compliance`: the bridle follows the pull like a spring, through a lag of a second or two),
how well that give (towing.bridle_give_*) predicts the bridle over 10 s from any instant, by
the target's rate then, against a fixed point (`give_prediction`), how far the bridle gives
for how large a change of the pull (`give_saturation`: the give's limit), and how far along
the pull per newton of tension (`series_compliance`: the net's part of the line's compliance).

    .venv/bin/python bench/bridle_wander.py [--seeds 16 17 ...] [--workers 2] [--tracks F.npz]

(--tracks: the full model's tracks kept in F, and read from it when it exists: the fit again
without the runs, some 3 minutes on 2 cores.)

Writes bench/results/bridle_wander.json: the fit (std_m, period_s, damping, the speed per
direction std_m omega0), the measured and fitted D, the compliance per lag, the give's
prediction and its saturation, the series compliance.
"""
from __future__ import annotations

import argparse
import json
from multiprocessing import get_context
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

RESULTS = Path(__file__).resolve().parent / 'results'
MISSION = Path(__file__).resolve().parents[1] / 'config' / 'default.yaml'
BAND_DEG_S = (1.0, 3.0)
SETTLE_S = 5.0  # after the line closed
DETREND_S = 120.0  # the compliance's running mean
COMPLIANCE_LAGS_S = (0.0, 0.5, 1.0, 2.0, 3.0, 5.0)
GIVE = (0.0321, 1.0)  # the give judged by give_prediction: m/N, lag (s); the compliance's fit
PREDICT_S, PREDICT_EVERY_S = 10.0, 2.0  # give_prediction's windows
PREDICT_BINS_DEG_S = (0.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 12.0, 20.0)
SATURATION_BELOW_DEG_S = 6.0  # give_saturation's windows: where the give is not held
SATURATION_BINS_N = (0.0, 1.0, 3.0, 6.0, 12.0, 40.0)
SATURATION_LARGE_N = 6.0
STARTS = [(s, p, z) for s in (0.05, 0.3, 1.0) for p in (30.0, 100.0, 300.0)
          for z in (0.3, 1.5, 5.0)]  # the fit's starts: std (m), period (s), damping


def bridle_track(seed: int) -> np.ndarray:
    """(T, 9): time, the bridle in the target's frame (3), the pull there (3), the rate, the
    tether's tension."""
    from tethernet_ros.capture.run import CaptureRun
    from tethernet_ros.config import load_config
    from tethernet_ros.physics.target import rotation, spin_rate_deg_s
    run = CaptureRun(load_config(MISSION, ['towing.net_model=full']), seed=seed)
    run.launch()
    s, rows = run.solver, []
    while not run.finished:
        run.advance(run.stride)
        if run.closed_s is None or s.time_s < run.closed_s + SETTLE_S:
            continue
        spool, bridle = s.rig.tether_end_points(s.x)
        r = rotation(np.ascontiguousarray(s.tstate[6:10]))
        pull = (spool - bridle) / np.linalg.norm(spool - bridle)
        rows.append([s.time_s, *((bridle - s.tstate[0:3]) @ r), *(pull @ r),
                     spin_rate_deg_s(s.tstate, s.target.params), s.rig.tether_tension_n])
    return np.array(rows)


def in_band(rate: np.ndarray) -> np.ndarray:
    """Where the target's rate (deg/s) lies in BAND_DEG_S."""
    return (rate >= BAND_DEG_S[0]) & (rate < BAND_DEG_S[1])


def structure(tracks: list[np.ndarray], lags: np.ndarray) -> np.ndarray:
    """D(lag) per direction perpendicular to the pull (m^2), both ends in the band."""
    out = []
    for lag in lags:
        parts = []
        for a in tracks:
            b, pull, band = a[:, 1:4], a[:, 4:7], in_band(a[:, 7])
            i = np.arange(len(a) - lag)
            i = i[band[i] & band[i + lag]]
            db = b[i + lag] - b[i]
            along = np.einsum('ij,ij->i', db, pull[i])
            parts.append(np.einsum('ij,ij->i', db, db) - along ** 2)
        out.append(np.concatenate(parts).mean() / 2.0)
    return np.array(out)


def _detrended(a: np.ndarray, n: int) -> np.ndarray:
    """The (T, k) series `a` less its running mean over n instants."""
    k = np.ones(n) / n
    return a - np.stack([np.convolve(a[:, j], k, mode='same') for j in range(a.shape[1])],
                        axis=1)


def _lagged(f: np.ndarray, lag_s: float, dt: float) -> np.ndarray:
    """The (T, 3) series `f` through a first-order lag of time constant lag_s."""
    if lag_s == 0.0:
        return f
    g = dt / lag_s  # y[i] = y[i - 1] + g (f[i] - y[i - 1]), y[0] = f[0]
    return lfilter([g], [1.0, g - 1.0], f, axis=0, zi=(1.0 - g) * f[:1])[0]


def _tangential(track: np.ndarray) -> np.ndarray:
    """(T, 3): the pull's part tangential to the body at the bridle, T (u - (u . n) n) (N),
    n the radial at the bridle."""
    b, pull, tension = track[:, 1:4], track[:, 4:7], track[:, 8]
    radial = b / np.linalg.norm(b, axis=1)[:, None]
    return tension[:, None] * (pull - np.einsum('ij,ij->i', pull, radial)[:, None] * radial)


def compliance(tracks: list[np.ndarray], dt: float) -> list[dict]:
    """Per first-order lag of COMPLIANCE_LAGS_S: the least-squares compliance (m/N) of the
    bridle's displacement on the tangential pull T (u - (u . n) n) (n the radial at the
    bridle), both less their running mean over DETREND_S, over the instants in the band (and
    DETREND_S / 2 from either end), and the share of the displacement's variance it explains."""
    n = int(DETREND_S / dt)
    out = []
    for lag_s in COMPLIANCE_LAGS_S:
        xs, ys = [], []
        for a in tracks:
            t, b, tangential = a[:, 0], a[:, 1:4], _tangential(a)
            keep = in_band(a[:, 7]) & (t > t[0] + DETREND_S / 2) & (t < t[-1] - DETREND_S / 2)
            xs.append(_detrended(_lagged(tangential, lag_s, dt), n)[keep].ravel())
            ys.append(_detrended(b, n)[keep].ravel())
        out.append({'lag_s': lag_s, **_fit(np.concatenate(xs), np.concatenate(ys))})
    return out


def _fit(x: np.ndarray, y: np.ndarray) -> dict:
    """The least-squares y = c x through the origin: c (m/N) and the share of y's variance
    it explains."""
    c = float(x @ y / (x @ x))
    return {'compliance_m_per_n': c, 'explained': float(1.0 - ((y - c * x) ** 2).sum() / (y @ y))}


def series_compliance(tracks: list[np.ndarray], dt: float) -> dict:
    """The bridle's give along the pull (toward the chaser) per newton of tension, both less
    their running mean over DETREND_S, through a 1 s lag, over the instants below
    SATURATION_BELOW_DEG_S: the net's part of the line's compliance in series with the main
    tether's (m/N), and the share of the displacement's variance it explains."""
    n = int(DETREND_S / dt)
    xs, ys = [], []
    for a in tracks:
        t, b, pull, rate, tension = a[:, 0], a[:, 1:4], a[:, 4:7], a[:, 7], a[:, 8]
        keep = (rate < SATURATION_BELOW_DEG_S) & (t > t[0] + DETREND_S / 2) & (
            t < t[-1] - DETREND_S / 2)
        xs.append(_detrended(_lagged(tension[:, None], 1.0, dt), n)[keep, 0])
        ys.append(np.einsum('ij,ij->i', _detrended(b, n), pull)[keep])
    return _fit(np.concatenate(xs), np.concatenate(ys))


def _windows(tracks: list[np.ndarray], dt: float):
    """Each window of PREDICT_S from every instant PREDICT_EVERY_S apart: (the track, its
    tangential pull, the window's first instant, its length in instants)."""
    n, every = int(round(PREDICT_S / dt)), int(round(PREDICT_EVERY_S / dt))
    for a in tracks:
        tangential = _tangential(a)
        for i in range(0, len(a) - n, every):
            yield a, tangential, i, n


def _binned(r: np.ndarray, edges: tuple) -> list[tuple[float, float, np.ndarray]]:
    """(lo, hi, mask of the rows of r whose first column lies in [lo, hi)) per bin of edges
    that holds any."""
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (r[:, 0] >= lo) & (r[:, 0] < hi)
        if m.any():
            out.append((lo, hi, m))
    return out


def give_prediction(tracks: list[np.ndarray], dt: float, compliance_m_per_n: float,
                    lag_s: float) -> list[dict]:
    """How well the asleep give (physics/wander.py's BridleGive, not held) predicts the
    bridle over PREDICT_S: from every instant PREDICT_EVERY_S apart, the RMS over the window
    of the bridle's displacement perpendicular to the pull less the give's (zero at the
    window's start: the lag started at the tangential pull then), against the displacement
    itself (a fixed bridle's error); medians over the windows by the target's rate at the
    start (PREDICT_BINS_DEG_S)."""
    rows = []
    for a, tangential, i, n in _windows(tracks, dt):
        window = slice(i, i + n)
        give = compliance_m_per_n * (_lagged(tangential[window], lag_s, dt) - tangential[i])
        moved = a[window, 1:4] - a[i, 1:4]
        u = a[window, 4:7]
        rms = [np.sqrt(np.mean(np.sum(d * d, axis=1) - np.einsum('ij,ij->i', d, u) ** 2))
               for d in (moved, moved - give)]
        rows.append((a[i, 7], *rms))
    r = np.array(rows)
    return [{'rate_deg_s': [lo, hi], 'windows': int(m.sum()),
             'fixed_error_m': float(np.median(r[m, 1])), 'give_error_m': float(np.median(r[m, 2]))}
            for lo, hi, m in _binned(r, PREDICT_BINS_DEG_S)]


def give_saturation(tracks: list[np.ndarray], dt: float, lag_s: float) -> dict:
    """How far the bridle gives over PREDICT_S for how large a change of the (lagged)
    tangential pull, from every instant PREDICT_EVERY_S apart at which the target turns
    slower than SATURATION_BELOW_DEG_S (both perpendicular to the pull at the window's end):
    per bin of the change (SATURATION_BINS_N) the windows, the compliance fitting them
    (sum d . dF / sum |dF|^2) and the median |d|; `limit_m`, the median |d| over the windows
    whose change exceeds SATURATION_LARGE_N."""
    rows = []
    for a, tangential, i, n in _windows(tracks, dt):
        if a[i, 7] >= SATURATION_BELOW_DEG_S:
            continue
        end = i + n - 1
        u = a[end, 4:7]
        change = _lagged(tangential[i:i + n], lag_s, dt)[-1] - tangential[i]
        moved = a[end, 1:4] - a[i, 1:4]
        change, moved = change - (change @ u) * u, moved - (moved @ u) * u
        rows.append((float(np.linalg.norm(change)), float(moved @ change),
                     float(np.linalg.norm(moved))))
    r = np.array(rows)
    bins = [{'change_n': [lo, hi], 'windows': int(m.sum()),
             'compliance_m_per_n': float(r[m, 1].sum() / (r[m, 0] ** 2).sum()),
             'moved_m_median': float(np.median(r[m, 2]))}
            for lo, hi, m in _binned(r, SATURATION_BINS_N)]
    return {'bins': bins, 'limit_m': float(np.median(r[r[:, 0] > SATURATION_LARGE_N, 2]))}


def oscillator_d(std_m: float, omega0: float, damping: float, lag_s: np.ndarray) -> np.ndarray:
    """D(lag) = <(x(t + lag) - x(t))^2> of x'' = -w0^2 x - 2 zeta w0 x' + noise, of
    stationary standard deviation std_m."""
    z, w0 = damping, omega0
    if z < 1.0:
        wd = w0 * np.sqrt(1.0 - z * z)
        c = np.exp(-z * w0 * lag_s) * (np.cos(wd * lag_s) + z * w0 / wd * np.sin(wd * lag_s))
    else:
        root = np.sqrt(max(z * z - 1.0, 1e-12))
        r1, r2 = w0 * (z - root), w0 * (z + root)
        c = (r2 * np.exp(-r1 * lag_s) - r1 * np.exp(-r2 * lag_s)) / (r2 - r1)
    return 2.0 * std_m ** 2 * (1.0 - c)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--seeds', type=int, nargs='+', default=list(range(16, 22)))
    p.add_argument('--workers', type=int, default=2)
    p.add_argument('--out', type=Path, default=RESULTS / 'bridle_wander.json')
    p.add_argument('--tracks', type=Path)
    args = p.parse_args()
    if args.tracks is not None and args.tracks.exists():
        kept = np.load(args.tracks)
        tracks = [kept[f'seed{seed}'] for seed in args.seeds]
    else:
        with get_context('spawn').Pool(args.workers) as pool:
            tracks = pool.map(bridle_track, args.seeds)
        if args.tracks is not None:
            np.savez(args.tracks, **{f'seed{seed}': a for seed, a in zip(args.seeds, tracks)})
    dt = float(np.median(np.diff(tracks[0][:, 0])))
    lags = np.unique(np.round(np.geomspace(1, 6000, 40)).astype(int))
    lag_s = lags * dt
    d = structure(tracks, lags)
    fits = [least_squares(lambda q: np.log(oscillator_d(*np.exp(q), lag_s)) - np.log(d),
                          np.log([std, 2 * np.pi / period, damping]))
            for std, period, damping in STARTS]
    res = min(fits, key=lambda r: r.cost)
    std_m, omega0, damping = (float(v) for v in np.exp(res.x))
    doc = {'seeds': args.seeds, 'band_deg_s': BAND_DEG_S, 'settle_s': SETTLE_S,
           'log_residual_rms': float(np.sqrt(2 * res.cost / len(d))),
           'fit': {'std_m': std_m, 'period_s': 2 * np.pi / omega0, 'damping': damping,
                   'speed_mps_per_direction': std_m * omega0},
           'lag_s': lag_s.tolist(), 'measured_rms_m': np.sqrt(d).tolist(),
           'fitted_rms_m': np.sqrt(oscillator_d(std_m, omega0, damping, lag_s)).tolist(),
           'compliance': compliance(tracks, dt),
           'give_prediction': give_prediction(tracks, dt, *GIVE),
           'give_saturation': give_saturation(tracks, dt, GIVE[1]),
           'series_compliance': series_compliance(tracks, dt),
           'instants_in_band': int(sum(in_band(a[:, 7]).sum() for a in tracks))}
    args.out.write_text(json.dumps(doc, indent=1))
    for row in doc['give_prediction']:
        print(f"rate {row['rate_deg_s'][0]:g}-{row['rate_deg_s'][1]:g} deg/s: over "
              f"{PREDICT_S:g} s the bridle off a fixed point {row['fixed_error_m'] * 1000:.0f} "
              f"mm, off the give {row['give_error_m'] * 1000:.0f} mm ({row['windows']} windows)")
    for row in doc['give_saturation']['bins']:
        print(f"pull's change {row['change_n'][0]:g}-{row['change_n'][1]:g} N over "
              f"{PREDICT_S:g} s: {row['compliance_m_per_n'] * 1000:.1f} mm/N, the bridle "
              f"{row['moved_m_median'] * 1000:.0f} mm (median, {row['windows']} windows)")
    print(f"give limit {doc['give_saturation']['limit_m'] * 1000:.0f} mm (the median over "
          f"changes above {SATURATION_LARGE_N:g} N)")
    series = doc['series_compliance']
    print(f"along the pull {series['compliance_m_per_n'] * 1000:.1f} mm/N, explaining "
          f"{series['explained']:.2f}")
    best = max(doc['compliance'], key=lambda r: r['explained'])
    print(f"compliance {best['compliance_m_per_n'] * 1000:.1f} mm/N through a {best['lag_s']:g} s "
          f"lag, explaining {best['explained']:.2f} of the detrended displacement")
    f = doc['fit']
    print(f"std {f['std_m']:.3f} m per direction, period {f['period_s']:.0f} s, damping "
          f"{f['damping']:.2f}, speed {f['speed_mps_per_direction'] * 1000:.1f} mm/s; "
          f"wrote {args.out}")


if __name__ == '__main__':
    main()
