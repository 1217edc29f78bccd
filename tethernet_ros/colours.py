"""The colours the views of the net share (RViz markers, Foxglove live view, replay, plots),
RGBA in [0, 1]."""
from __future__ import annotations

import numpy as np

SLACK_RGBA = (0.6, 0.6, 0.6, 0.6)
BLOCK_RGBA = (1.0, 0.55, 0.0, 1.0)
NODE_RGBA = (0.1, 0.4, 0.9, 1.0)
CHASER_RGBA = (0.6, 0.6, 0.65, 0.9)
BODY_RGBA = (0.75, 0.75, 0.7, 0.9)
WING_RGBA = (0.2, 0.3, 0.8, 0.8)
CLOSING_RGBA = (0.85, 0.15, 0.15, 1.0)  # the closing line where it is drawn in one colour
TETHER_RGBA = (0.1, 0.6, 0.25, 1.0)    # the main tether, likewise


def tension_rgba(tension_n: np.ndarray, scale_n: float) -> np.ndarray:
    """(e, 4) RGBA per element: slack (T <= 0) grey, taut from blue (0 N) to red (`scale_n`
    and above)."""
    frac = np.clip(tension_n / scale_n, 0.0, 1.0)
    rgba = np.empty((len(tension_n), 4))
    rgba[:, 0], rgba[:, 1], rgba[:, 2], rgba[:, 3] = frac, 0.2, 1.0 - frac, 1.0
    rgba[tension_n <= 0.0] = SLACK_RGBA
    return rgba
