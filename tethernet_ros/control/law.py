"""The law interface: a law maps what it senses to a command (`Law`: Sense -> Command), and
the built-in laws that implement it (docs/gnc.md, "Your own law").

A law is stateful only in what it fixes when it starts (the detumble laws: the separation to
hold, the centres' distance at their first Sense). It does not saturate: whoever flies the
command does (CaptureRun, or a GNC node with control/command.saturate before sending).
"""
from __future__ import annotations

from typing import Protocol

import numpy as np

from tethernet_ros.config import Config
from tethernet_ros.control.command import Command
from tethernet_ros.control.detumble import detumble_command
from tethernet_ros.control.sense import Sense
from tethernet_ros.control.two_point import two_point_command


class Law(Protocol):
    """What every law implements: the built-in ones here, the example node's, a user's."""

    def command(self, sense: Sense) -> Command:
        """The command for this Sense (not saturated)."""
        ...


class DetumbleLaw:
    """The built-in detumble controller with one tether (control/detumble.py: detumble.law
    damping or lever)."""

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        self.separation_ref_m: float | None = None  # the centres' distance at the start

    def command(self, sense: Sense) -> Command:
        """detumble_command at the separation of the first Sense."""
        return detumble_command(self.cfg, sense, self._separation_m(sense))

    def _separation_m(self, sense: Sense) -> float:
        if self.separation_ref_m is None:
            self.separation_ref_m = float(np.linalg.norm(sense.chaser_position_m
                                                         - sense.target_position_m))
        return self.separation_ref_m


class TwoPointLaw(DetumbleLaw):
    """The built-in law for two attachments (control/two_point.py; Sense.pair set)."""

    def command(self, sense: Sense) -> Command:
        """two_point_command on the pair's ends, at the separation of the first Sense."""
        return two_point_command(self.cfg, sense, sense.pair, self._separation_m(sense))


def builtin_law(cfg: Config) -> Law:
    """The built-in detumble controller for the rig: TwoPointLaw with tether.attachments 2,
    else DetumbleLaw."""
    return TwoPointLaw(cfg) if cfg.tether.attachments == 2 else DetumbleLaw(cfg)
