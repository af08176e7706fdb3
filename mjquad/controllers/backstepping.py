"""Back-stepping controller (MODEL_AND_CONTROL.md §4), all four channels plus the outer x/y loop.

Per channel with gains (ka, kb): z1 = xd - x, z2 = x' - xd' - ka z1, and
v = z1 - kb z2 + xd'' + ka (xd' - x'), so that V = (z1^2 + z2^2)/2 obeys V' = -ka z1^2 - kb z2^2
(nominal, unsaturated). With a fuzzy scheduler and ``compensate``, v gains + ka' z1 (§7).
"""
from __future__ import annotations

from mjquad.controllers.base import CompiledController
from mjquad.controllers.gains import DEFAULT_BACKSTEPPING


class BacksteppingController(CompiledController):
    """gains: k1..k8 (8,) or (N, 8); position_gains: k9..k12. See CompiledController for the options."""

    name = "backstepping"
    form = 0

    def __init__(self, params, gains=DEFAULT_BACKSTEPPING, **options):
        super().__init__(params, gains, **options)
