"""The post-capture figure of a run log: the target's rate, its envelope, its rate about the
centre-to-bridle axis and a GNC node's estimate of it, the main tether's tension and setpoint,
the separation, the chaser's force; from the wrap to the end (the setpoint, the force and their
limits as `~/control/state` logged them)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from tethernet_ros.logs.post_capture import PostCapture
from tethernet_ros.plots import figures
from tethernet_ros.plots.figures import plt


def post_capture_figure(post: PostCapture, outcome: dict | None, path: Path) -> Path:
    """Four panels against simulated time from the wrap (the whole log without one): rate,
    its 10 s envelope, the rate about the centre-to-bridle axis (from the line's closing) and a
    GNC node's estimate of the rate (if logged);
    tension, the winch setpoint asked and applied, the tension limit; separation and the safe
    distance; the chaser force asked and applied (|F|: a clipped command shows as the gap
    between the two) and its limit. The line's closing and the detumble's start as vertical
    lines."""
    outcome = outcome or {}
    start = outcome.get('wrap_time_s') or 0.0
    fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True)

    def plot(ax, t, y, **style):
        keep = t >= start
        ax.plot(t[keep], np.asarray(y, float)[keep], lw=1.0, **style)

    ax = axes[0]
    plot(ax, post.t, post.rate_deg_s, color='tab:blue', label='target rate')
    plot(ax, post.t, post.envelope_deg_s, color='tab:red', label='largest over the last 10 s')
    plot(ax, post.share_t, post.axial_rate_deg_s, color='tab:green',
         label='about the centre-to-bridle axis')
    if len(post.estimate_t):
        plot(ax, post.estimate_t, post.estimate_rate_deg_s, color='tab:purple', ls='--',
             label='estimated (GNC node)')
    ax.set_ylabel('rate (deg/s)')
    ax = axes[1]
    plot(ax, post.tether_t, post.tension_n, color='tab:blue', label='main tether tension')
    plot(ax, post.control_t, post.setpoint_cmd_n, color='tab:orange', ls='--',
         label='winch setpoint asked')
    plot(ax, post.control_t, post.setpoint_n, color='tab:orange', label='winch setpoint applied')
    plot(ax, post.control_t, post.tension_limit_n, color='k', ls='--', label='tension limit')
    ax.set_ylabel('tension (N)')
    ax = axes[2]
    plot(ax, post.t, post.separation_m, color='tab:blue', label='chaser to target centres')
    ax.axhline(post.safe_distance_m, color='k', ls='--', lw=0.8, label='safe distance')
    ax.set_ylabel('separation (m)')
    ax = axes[3]
    plot(ax, post.control_t, post.force_cmd_n, color='tab:orange', ls='--', label='asked')
    plot(ax, post.control_t, post.force_n, color='tab:blue', label='applied (saturated)')
    plot(ax, post.control_t, post.max_force_n, color='k', ls='--', label='force limit')
    ax.set_ylabel('chaser |force| (N)')
    ax.set_xlabel('simulated time (s)')
    for ax in axes:
        for key, style in (('closed_s', ':'), ('detumble_start_s', '-.')):
            if outcome.get(key) is not None:
                ax.axvline(outcome[key], color='grey', ls=style, lw=0.8)
        ax.grid(alpha=0.3)
        ax.legend(loc='upper right', fontsize=8)
    closed, tumble = outcome.get('closed_s'), outcome.get('detumble_start_s')
    marks = ', '.join(f'{name} {t:.1f} s' for name, t in (('line closed', closed),
                                                          ('detumble from', tumble)) if t)
    axes[0].set_title(f'after the wrap ({start:.1f} s)' + (f': {marks}' if marks else ''))
    return figures._save(fig, path, 120)
