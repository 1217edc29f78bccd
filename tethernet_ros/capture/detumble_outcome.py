"""How far a detumble got: the target's rate envelope (residual_rate_deg_s, detumbled_s) and
what a single tether does not reach (the momentum shares along the pull's line and the
centre-to-bridle axis, the axial rate; docs/gnc.md, "The built-in detumble controller"). Outcome
metrics of a run, from the same Sense the laws read; pure functions.
"""
from __future__ import annotations

import numpy as np

from tethernet_ros.control.sense import Sense, bridle_axis, line_and_swing
from tethernet_ros.physics.target import norm3

ENVELOPE_S = 10.0  # residual_rate_deg_s, axial_rate_deg_s: the largest over this last span
SHARES_EVERY_S = 1.0  # the outcome's series of the momentum shares (the bag: every instant)


def momentum_shares(s: Sense) -> dict[str, float]:
    """The shares of the target's angular momentum (|H . a| / |H|) along the pull's line u
    and along the centre-to-bridle axis r: the parts the tether alone cannot reach."""
    u, _ = line_and_swing(s)
    h = s.target_momentum
    norm = float(norm3(h))
    if norm == 0.0:
        return {'along_line': 0.0, 'along_bridle_axis': 0.0}
    return {'along_line': abs(float(h @ u)) / norm,
            'along_bridle_axis': abs(float(h @ bridle_axis(s))) / norm}


def axial_rate_deg_s(s: Sense) -> float:
    """The target's rate about the centre-to-bridle axis, |omega . r| / |r| (deg/s): the part
    of its spin on which no tension of a single tether acts directly (its torque T r x u is
    normal to r)."""
    return float(np.degrees(abs(float(s.target_omega_rad_s @ bridle_axis(s)))))


# out_of_reach's names (and ~/metrics')
REACH_KEYS = ('momentum_along_line', 'momentum_along_bridle_axis', 'target_axial_rate_deg_s')


def out_of_reach(s: Sense) -> dict[str, float]:
    """What a single tether does not reach, by its `~/metrics` names: momentum_along_line
    and momentum_along_bridle_axis (momentum_shares), target_axial_rate_deg_s."""
    shares = momentum_shares(s)
    return {'momentum_along_line': shares['along_line'],
            'momentum_along_bridle_axis': shares['along_bridle_axis'],
            'target_axial_rate_deg_s': axial_rate_deg_s(s)}


def reach_outcome(time_s: np.ndarray, samples: dict[str, np.ndarray], every: int) -> dict:
    """From out_of_reach at the record instants `time_s` since the line closed (`samples`:
    an array per REACH_KEYS name): axial_rate_deg_s, the largest target_axial_rate_deg_s over
    the last ENVELOPE_S (as residual_rate_deg_s); momentum_shares, every `every`-th instant's
    shares {time_s, along_line, along_bridle_axis}; both None without samples (the line
    never closed)."""
    if not len(time_s):
        return {'axial_rate_deg_s': None, 'momentum_shares': None}
    return {'axial_rate_deg_s': last_span_max(time_s, samples['target_axial_rate_deg_s']),
            'momentum_shares': {
                'time_s': [float(t) for t in time_s[::every]],
                'along_line': [float(v) for v in samples['momentum_along_line'][::every]],
                'along_bridle_axis': [float(v) for v in
                                      samples['momentum_along_bridle_axis'][::every]]}}


def last_span_max(time_s: np.ndarray, values: np.ndarray) -> float:
    """The largest value over the last ENVELOPE_S of the instants (the last one is now)."""
    return float(values[time_s >= time_s[-1] - ENVELOPE_S - 1e-9].max())


def rate_envelope(time_s: np.ndarray, rate_deg_s: np.ndarray, done_deg_s: float) -> dict:
    """From the target's rate at the record instants so far (the last one is now):
    residual_rate_deg_s, the largest rate over the last ENVELOPE_S (a libration's rate passes
    through zero: one instant says little), and detumbled_s, the instant from which that
    envelope stays below `done_deg_s` (ENVELOPE_S after the rate was last at or above it;
    None if that is still to come)."""
    now = float(time_s[-1])
    above = np.flatnonzero(rate_deg_s >= done_deg_s)
    since = float(time_s[above[-1]]) + ENVELOPE_S if above.size else float(time_s[0])
    return {'residual_rate_deg_s': last_span_max(time_s, rate_deg_s),
            'detumbled_s': since if since <= now + 1e-9 else None}
