"""Integral back-stepping (MODEL_AND_CONTROL.md §4.4): back-stepping with the integral of the tracking error
in its first step, so that a constant disturbance (a wrong mass, a weak rotor, a steady wind) leaves no
steady-state error.

Per channel with gains (ka, kb) and ki > 0: z1 = xd - x, chi = int z1 dt, alpha = xd' + ka z1 + ki chi,
z2 = x' - alpha, and v = z1 - kb z2 + xd'' + ka (xd' - x') + ki z1, so that
V = (ki chi^2 + z1^2 + z2^2) / 2 obeys V' = -ka z1^2 - kb z2^2 (nominal, unsaturated). The error dynamics
have the characteristic polynomial s^3 + (ka + kb) s^2 + (1 + ka kb + ki) s + ki kb (stable for all
positive gains). Anti-windup: ki kb chi is clamped to the channel's authority (``integral_limits``), chi
integrates the error clipped to +-``integral_band`` (so a large reference step winds it up less), and chi
stops growing while the mixer saturates. Channels with ki = 0 fly the plain back-stepping law.
"""
from __future__ import annotations

import numpy as np

from mjquad.controllers.base import CompiledController
from mjquad.controllers.gains import (
    DEFAULT_BACKSTEPPING,
    DEFAULT_INTEGRAL,
    DEFAULT_INTEGRAL_BAND,
    DEFAULT_INTEGRAL_LIMITS,
    check_integral,
)
from mjquad.errors import InputError


class IntegralBacksteppingController(CompiledController):
    """Back-stepping with integral action.

    gains: k1..k8 (8,) or (N, 8); position_gains: k9..k12.  integral_gains: ki of phi, theta, psi, z, x, y
    (6,) or (N, 6), 1/s, >= 0 (default :data:`~mjquad.controllers.gains.DEFAULT_INTEGRAL`: z 2, x and y 0.5,
    attitude off).  integral_limits: (6,) authority of each integral, rad/s^2 or m/s^2 (default
    :data:`~mjquad.controllers.gains.DEFAULT_INTEGRAL_LIMITS`).  integral_band: (6,) rad or m, the error
    each integral integrates is clipped to +-band (default 0.2). Other options: CompiledController.
    """

    name = "integral-backstepping"
    form = 0

    def __init__(self, params, gains=DEFAULT_BACKSTEPPING, *, integral_gains=DEFAULT_INTEGRAL,
                 integral_limits=DEFAULT_INTEGRAL_LIMITS, integral_band=DEFAULT_INTEGRAL_BAND, **options):
        self.integral_gains = check_integral(integral_gains, "integral gains")
        for what, value in (("integral limits", integral_limits), ("integral band", integral_band)):
            a = check_integral(value, what, positive=True)
            if a.ndim != 1:
                raise InputError(f"{what} must be 6 numbers (one per channel), not a batch")
            setattr(self, what.replace(" ", "_"), a)
        super().__init__(params, gains, **options)

    def set_integrals(self, chi) -> None:
        """Set chi (N, 6) or (6,) (rad s, m s) for the next step, after reset (the linear analysis
        differentiates the law with respect to the integrator states, mjquad.analysis.linear)."""
        from mjquad.controllers import kernel as K
        chi = np.asarray(chi, dtype=float)
        if chi.shape[-1] != 6 or not np.all(np.isfinite(chi)):
            raise InputError(f"integrals must be 6 finite numbers per vehicle, got shape {chi.shape}")
        self._cs[:, K.CS_CHI:K.CS_CHI + 6] = chi

    @property
    def integrals(self) -> np.ndarray:
        """chi (N, 6): the integrals of the errors of phi, theta, psi, z, x, y (rad s, m s) for the next step."""
        from mjquad.controllers import kernel as K
        return self._cs[:, K.CS_CHI:K.CS_CHI + 6].copy()
