"""The example GNC node's bridle, offline on a bag of its run: the fit against the closing guess.

Replays capture/bridle.BridleFit on what the example node measures, from the capture node's
bag of a sensor-on run (bench/gnc_example.py's): the example's estimate (`~/estimate/target_odom`),
the chaser's odometry, the tether's paid-out length and tension. Against the true bridle (the
tether's end on the net in the bag's markers, 1 Hz, from 20 s after the closing): the error
|r_b - r_true| and, where the true swing u . (omega x r) exceeds 0.02 m/s, how often the
law's swing has the true sign, for the fit and for the guess at the closing it starts from.

    .venv/bin/python bench/bridle_fit.py BAG [BAG ...]
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from tethernet_ros.capture.bridle import BridleFit, closing_guess, stretched_length_m
from tethernet_ros.capture.outcome import rotations
from tethernet_ros.logs.reader import load

SWING_MPS = 0.02  # the swings whose sign is judged


def compared(bag: Path) -> dict:
    """The fit's and the guess's error and swing-sign agreement on one bag."""
    d = load(bag)
    cfg, closed = d.config, d.outcome['closed_s']
    ea = cfg.tether.modulus_pa * math.pi * cfg.tether.diameter_m ** 2 / 4
    keys = [np.round(x, 6) for x in (d.estimate_t, d.tether_t, d.chaser_t, d.target_t)]
    t = np.intersect1d(np.intersect1d(keys[0], keys[1]), keys[2])
    ie, it, ic, ig = (np.searchsorted(k, t) for k in keys)
    r_est, p_est = rotations(d.estimate_pose[ie][:, [6, 3, 4, 5]]), d.estimate_pose[ie][:, :3]
    r_c = rotations(d.chaser_pose[ic][:, [6, 3, 4, 5]])
    spool = d.chaser_pose[ic][:, :3] + r_c[:, :, 0] * 0.5 * cfg.chaser.size_m
    w_est = np.einsum('kij,kj->ki', r_est, d.estimate_twist[ie][:, 3:6])
    r_true, p_true = rotations(d.target_pose[ig][:, [6, 3, 4, 5]]), d.target_pose[ig][:, :3]
    w_true = np.einsum('kij,kj->ki', r_true, d.target_twist[ig][:, 3:6])
    tension = d.tether_tension_n[it]
    d_body = np.einsum('kji,kj->ki', r_est, spool - p_est)
    tg, k0 = cfg.target, int(np.searchsorted(t, closed))  # the law's start, as in the node
    guess = closing_guess(d_body[k0], 0.5 * tg.body_x_m)
    fit = BridleFit(guess, reach_m=0.5 * math.hypot(tg.body_x_m, tg.body_y_m, tg.body_z_m))
    fitted = np.zeros_like(d_body)
    for k in range(k0, len(t)):
        fitted[k] = fit.add(t[k], d_body[k], stretched_length_m(
            d.tether_paid_out_m[it][k], tension[k], ea), tension[k])
    errors, agree = {'fit': [], 'guess': []}, {'fit': [], 'guess': []}
    for time_s, points in zip(d.marker_t, d.tethers):
        if points is None or time_s < closed + 20.0:
            continue
        j = min(int(np.searchsorted(t, time_s)), len(t) - 1)
        spool_true, bridle_true = points[0], points[1]
        u_true = (spool_true - bridle_true) / np.linalg.norm(spool_true - bridle_true)
        swing_true = u_true @ np.cross(w_true[j], bridle_true - p_true[j])
        for name, r_b in (('fit', fitted[j]), ('guess', guess)):
            errors[name].append(float(np.linalg.norm(r_b - r_true[j].T @ (bridle_true
                                                                          - p_true[j]))))
            r_w = r_est[j] @ r_b
            u = spool[j] - p_est[j] - r_w
            if abs(swing_true) > SWING_MPS:
                agree[name].append(np.sign(u @ np.cross(w_est[j], r_w)) == np.sign(swing_true))
    return {name: {'sign_agreement': float(np.mean(agree[name])), 'judged': len(agree[name]),
                   'error_median_m': float(np.median(errors[name])),
                   'error_p90_m': float(np.percentile(errors[name], 90))} for name in errors}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('bags', nargs='+', type=Path)
    for bag in ap.parse_args(argv).bags:
        for name, row in compared(bag).items():
            print(f"{bag.name} {name:5s}: swing sign right in {row['sign_agreement']:.2f} of "
                  f"{row['judged']}; |r_b - r_true| median {row['error_median_m']:.2f} m, "
                  f"90th percentile {row['error_p90_m']:.2f} m")
    return 0


if __name__ == '__main__':
    sys.exit(main())
