"""Input-output feedback linearisation (MODEL_AND_CONTROL.md §5).

Per channel with gains (c1, c0): v = yd'' + c1 (yd' - y') + c0 (yd - y), so that e'' + c1 e' + c0 e = 0.
The outer x/y loop uses the same form; its gains default to the map of the back-stepping defaults, so both
controllers fly the same outer loop. Back-stepping with (ka, kb) equals IOFL with (ka + kb, 1 + ka kb).
"""
from __future__ import annotations

from mjquad.controllers.base import CompiledController
from mjquad.controllers.gains import (
    DEFAULT_BACKSTEPPING,
    DEFAULT_POSITION,
    critically_damped_iofl,
    iofl_from_backstepping,
)

#: Default IOFL gains: critically damped with the natural frequencies of the back-stepping defaults.
DEFAULT_IOFL = tuple(critically_damped_iofl(DEFAULT_BACKSTEPPING).tolist())


class IOFLController(CompiledController):
    """gains: (c1, c0) per channel, [c1_phi, c0_phi, c1_theta, c0_theta, c1_psi, c0_psi, c1_z, c0_z]."""

    name = "iofl"
    form = 1

    def __init__(self, params, gains=DEFAULT_IOFL, **options):
        super().__init__(params, gains, **options)

    def _position_default(self):
        return iofl_from_backstepping(DEFAULT_POSITION)

    @classmethod
    def from_backstepping(cls, params, k, position_gains=DEFAULT_POSITION, **options) -> IOFLController:
        """The IOFL controller algebraically identical to back-stepping with gains k (§5)."""
        return cls(params, iofl_from_backstepping(k), position_gains=iofl_from_backstepping(position_gains),
                   **options)
