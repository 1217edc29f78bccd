"""What the one-tether detumble leaves: the body's swing about the pull's line, window by window.

Run: python bench/libration.py [--seeds 0 1 ...] [--set key=value ...] [--processes N] [--out
FILE] (writes bench/results/libration.json). For each seed the default mission
(config/default.yaml, 180 s) is flown and, at every record instant from --start-s on, the
centre-to-bridle axis a is compared with the pull's line u (bridle to spool): the swing angle
theta = angle(a, u), 0 when the centre hangs straight behind the bridle. The axis moves at a' =
omega x a; across u that motion splits into a radial part (along the direction in which theta
grows: the pendulum's swing, whose 1 - cos theta the winch's tension swing can take out) and an
azimuthal part (around u: a cone about the line; the pull's torque T r x u has no component
along u, so no tension changes it). Per window of --window-s: theta's mean, smallest and largest
(deg), the RMS radial and azimuthal speeds of a (deg/s), the target's mean rate (deg/s), the
tension's and the setpoint's mean and spread (N) and the tether's mean power on the rotation T u
. (omega x r) (mW; negative: taken out).
"""
from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tethernet_ros.capture.run import CaptureRun  # noqa: E402
from tethernet_ros.config import load_config  # noqa: E402
from tethernet_ros.control.sense import bridle_axis, line_and_swing  # noqa: E402

MISSION = ROOT / 'config' / 'default.yaml'
RESULTS = ROOT / 'bench' / 'results' / 'libration.json'


def axis_motion(a: np.ndarray, u: np.ndarray, omega: np.ndarray) -> tuple[float, float, float]:
    """The swing angle theta (rad) of the unit axis a from the unit line u, and the radial and
    azimuthal parts (rad/s) of a' = omega x a: along the direction across u in which theta
    grows, and around u."""
    theta = float(np.arccos(np.clip(a @ u, -1.0, 1.0)))
    across = a - (a @ u) * u
    size = float(np.linalg.norm(across))
    moving = np.cross(omega, a)
    if size <= 1e-9:  # on the line: every motion is radial
        return theta, float(np.linalg.norm(moving)), 0.0
    return (theta, float(moving @ across) / size,
            float(moving @ np.cross(u, across)) / size)


def sample(run: CaptureRun) -> list[float]:
    """[time s, theta rad, radial and azimuthal speed of a rad/s, rate rad/s, tension N,
    setpoint N, power W] now."""
    s = run._sense()
    u, swing = line_and_swing(s)
    w = s.target_omega_rad_s
    theta, radial, azimuthal = axis_motion(bridle_axis(s), u, w)
    rig = run.solver.rig
    tension = rig.tether_tension_n
    return [run.time_s, theta, radial, azimuthal, float(np.linalg.norm(w)), tension,
            rig.winch_setpoint_n, tension * swing]


def windows(rows: np.ndarray, start_s: float, window_s: float) -> list[dict]:
    """The per-window figures of the module's docstring."""
    t = rows[:, 0]
    out = []
    edge = start_s
    while edge < t[-1]:
        m = (t >= edge) & (t < edge + window_s)
        if m.any():
            _, theta, radial, azimuthal, rate, tension, setpoint, power = rows[m].T
            out.append({'from_s': round(edge, 3), 'theta_mean_deg': float(np.degrees(theta.mean())),
                        'theta_min_deg': float(np.degrees(theta.min())),
                        'theta_max_deg': float(np.degrees(theta.max())),
                        'radial_rms_deg_s': float(np.degrees(np.sqrt(np.mean(radial ** 2)))),
                        'azimuthal_rms_deg_s': float(np.degrees(np.sqrt(np.mean(azimuthal ** 2)))),
                        'rate_mean_deg_s': float(np.degrees(rate.mean())),
                        'tension_mean_n': float(tension.mean()),
                        'tension_sd_n': float(tension.std()),
                        'setpoint_mean_n': float(setpoint.mean()),
                        'setpoint_sd_n': float(setpoint.std()),
                        'power_mean_mw': float(1e3 * power.mean())})
        edge += window_s
    return out


def fly(seed: int, overrides: list[str], start_s: float, window_s: float) -> dict:
    """One seed's mission, sampled at every record instant from start_s."""
    run = CaptureRun(load_config(MISSION, overrides), seed=seed)
    run.launch()
    rows = []
    while not run.finished:
        run.advance(run.stride)
        if run.time_s >= start_s and run.solver.rig.winch_mode == 'winch':
            rows.append(sample(run))
    outcome = run.outcome()
    return {'seed': seed, 'result': outcome['result'],
            'residual_rate_deg_s': outcome['residual_rate_deg_s'],
            'windows': windows(np.array(rows), start_s, window_s) if rows else []}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seeds', nargs='+', type=int, default=[0])
    ap.add_argument('--set', action='append', default=[], help='an override key=value')
    ap.add_argument('--start-s', type=float, default=20.0)
    ap.add_argument('--window-s', type=float, default=10.0)
    ap.add_argument('--processes', type=int, default=2, help='seeds flown at once')
    ap.add_argument('--out', type=Path, default=RESULTS)
    args = ap.parse_args()
    runs = []
    with ProcessPoolExecutor(max_workers=args.processes) as pool:
        flown = pool.map(partial(fly, overrides=args.set, start_s=args.start_s,
                                 window_s=args.window_s), args.seeds)
        for run in flown:  # in seed order
            runs.append(run)
            print(f'seed {run["seed"]}: {run["result"]}, residual '
                  f'{run["residual_rate_deg_s"]:.2f} deg/s', file=sys.stderr, flush=True)
    text = json.dumps({'benchmark': 'libration', 'case': MISSION.name, 'overrides': args.set,
                       'start_s': args.start_s, 'window_s': args.window_s, 'runs': runs}, indent=1)
    args.out.write_text(text + '\n')
    print(text)


if __name__ == '__main__':
    main()
