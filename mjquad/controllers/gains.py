"""Gains: defaults, validation, the back-stepping <-> IOFL map, and gains files.

Back-stepping gains k = [k1..k8] pair up per channel as (k1, k2) roll, (k3, k4) pitch, (k5, k6) yaw,
(k7, k8) altitude (MODEL_AND_CONTROL.md §4.2, erratum E19); k9..k12 are the outer x, y loop (§4.3).
IOFL gains are (c1, c0) per channel (§5). Back-stepping with (ka, kb) equals IOFL with
(c1, c0) = (ka + kb, 1 + ka kb).

A gains file is JSON: {"k": [k1..k8], ...} (e.g. written by scripts/tune.py), optionally with
"position": [k9..k12] and, for IOFL, "c": [c1_phi, c0_phi, c1_theta, c0_theta, c1_psi, c0_psi, c1_z, c0_z].
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mjquad.errors import InputError

#: Hand-tuned back-stepping gains (--tuner fixed): roll/pitch (6, 6), yaw (3, 3), altitude (2, 2).
#: Inner natural frequencies sqrt(1 + ka kb) = 6.1, 6.1, 3.2, 2.2 rad/s with damping 0.99, 0.99, 0.95, 0.89;
#: they fly every scenario on the default plant (motor lag 0.02 s, 500 Hz) without saturating in steady flight.
DEFAULT_BACKSTEPPING = (6.0, 6.0, 6.0, 6.0, 3.0, 3.0, 2.0, 2.0)
#: Outer x/y loop (k9..k12): omega_n = 1.41 rad/s, zeta = 0.71, below a third of the slowest inner loop.
DEFAULT_POSITION = (1.0, 1.0, 1.0, 1.0)
GAIN_NAMES = tuple(f"k{i}" for i in range(1, 9))
#: Integral back-stepping (MODEL_AND_CONTROL.md §4.4): integral gains ki of phi, theta, psi, z, x, y, 1/s (0: no
#: integral in that channel). Defaults: z 3.0 (with (k7, k8) = (2, 2) the error poles are -1.36, -1.32 +- 1.63j:
#: s^3 + (ka + kb) s^2 + (1 + ka kb + ki) s + ki kb), x and y 0.5 (with (1, 1): slowest pole -0.24 rad/s, well
#: below the position loop's 1.41 rad/s), attitude off (no steady attitude error to remove in the scenarios).
#: Chosen on the linear error model with the band below: a 30 % mass error is gone to 1 mm within 5 s (peak sag
#: 0.34 m) while the 1 m z step overshoots 17 % (29 % at ki_z = 2 without the band).
INTEGRAL_GAIN_NAMES = ("ki_phi", "ki_theta", "ki_psi", "ki_z", "ki_x", "ki_y")
DEFAULT_INTEGRAL = (0.0, 0.0, 0.0, 3.0, 0.5, 0.5)
#: Anti-windup band: each integral integrates its error clipped to +-band (rad or m).
DEFAULT_INTEGRAL_BAND = (0.2, 0.2, 0.2, 0.2, 0.2, 0.2)
#: Anti-windup: the largest share ki kb chi of a channel's virtual input (rad/s^2 for attitude, m/s^2 for
#: positions). z: 0.5 g (a mass error up to +50 %), x, y: 2 m/s^2 (0.2 rad of tilt), attitude 10 rad/s^2.
DEFAULT_INTEGRAL_LIMITS = (10.0, 10.0, 10.0, 4.905, 2.0, 2.0)
#: The GA's genes for integral back-stepping (the four unit steps fly attitude and altitude, position loop off):
#: k1..k8 then the integral *rates* r = ki / ka of phi, theta, psi, z (1/s; ka = k1, k3, k5, k7: the zero of
#: ka + ki / s sits at -r, so r is the integral's speed whatever ka is; mjquad/tuning/families.py says why).
INTEGRAL_GENES = GAIN_NAMES + ("r_phi", "r_theta", "r_psi", "r_z")
#: log10 bounds of the genes: the pairs as the plain GA ([0.1, 100]), the integral rates [0.01, 10] 1/s.
INTEGRAL_GENE_BOUNDS = ((-1.0,) * 8 + (-2.0,) * 4, (2.0,) * 8 + (1.0,) * 4)
#: The first gain of each inner pair (phi, theta, psi, z): k1, k3, k5, k7.
_KA = slice(0, 8, 2)


def integral_rates_to_gains(k, rates) -> np.ndarray:
    """k (..., 8) and integral rates r (..., 4) of phi, theta, psi, z (1/s) -> ki (..., 6) in 1/s:
    ki_c = r_c ka_c, ki_x and ki_y the defaults."""
    k, r = np.asarray(k, dtype=float), np.asarray(rates, dtype=float)
    shape = np.broadcast_shapes(k.shape[:-1], r.shape[:-1])
    ki = np.broadcast_to(np.asarray(DEFAULT_INTEGRAL, dtype=float), shape + (6,)).copy()
    ki[..., :4] = r * k[..., _KA]
    return ki


def integral_genes_to_gains(genes) -> tuple[np.ndarray, np.ndarray]:
    """GA genes (..., 12) in log10 units (INTEGRAL_GENES: k1..k8, r_phi..r_z) -> (k (..., 8), ki (..., 6))
    with ki_c = r_c ka_c and ki_x = ki_y = the defaults."""
    g = 10.0 ** np.asarray(genes, dtype=float)
    return g[..., :8], integral_rates_to_gains(g[..., :8], g[..., 8:12])


def check_integral(values, what: str, *, positive: bool = False) -> np.ndarray:
    """Validate integral gains or limits: 6 finite numbers >= 0 (> 0 when positive), or a batch (N, 6)."""
    if not _all_numbers(values):
        raise InputError(f"{what} must be 6 numbers, got {values!r}")
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError):          # ragged nesting, e.g. [[1], 1, 1, 1, 0.5, 0.5]
        raise InputError(f"{what} must be 6 numbers, got {values!r}") from None
    if a.ndim not in (1, 2) or a.shape[-1] != 6 or not np.all(np.isfinite(a)) or np.any(a < 0) \
            or (positive and np.any(a <= 0)):
        raise InputError(f"{what} must be 6 finite numbers {'> 0' if positive else '>= 0'} "
                         f"({', '.join(INTEGRAL_GAIN_NAMES)}), got {a.tolist()}")
    return a


def iofl_from_backstepping(k) -> np.ndarray:
    """Map back-stepping pairs (ka, kb) to IOFL pairs (c1, c0) = (ka + kb, 1 + ka kb); shape (..., 2m)."""
    k = np.asarray(k, dtype=float)
    ka, kb = k[..., 0::2], k[..., 1::2]
    c = np.empty_like(k)
    c[..., 0::2] = ka + kb
    c[..., 1::2] = 1.0 + ka * kb
    return c


def critically_damped_iofl(k) -> np.ndarray:
    """IOFL pairs with the natural frequency of the back-stepping pairs k and damping 1: (2 wn, wn^2)."""
    k = np.asarray(k, dtype=float)
    wn2 = 1.0 + k[..., 0::2] * k[..., 1::2]
    c = np.empty_like(k)
    c[..., 0::2] = 2.0 * np.sqrt(wn2)
    c[..., 1::2] = wn2
    return c


def check_gains(values, n: int, what: str) -> np.ndarray:
    """Validate a gain vector (or a batch (N, n)): numbers (not booleans or strings: JSON true is not a
    gain of 1), finite, positive, n entries. Raises InputError."""
    if not _all_numbers(values):
        raise InputError(f"{what} must be a list of {n} positive numbers (not true/false or strings), "
                         f"got {values!r}")
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a list of {n} positive numbers, got {values!r}") from None
    if a.ndim == 0 or a.shape[-1] != n or a.ndim > 2:
        raise InputError(f"{what} must have {n} entries, got shape {a.shape} ({values!r})")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{what} must be finite numbers, got {a.tolist()}")
    if np.any(a <= 0):
        raise InputError(f"{what} must all be > 0 (stability of each channel needs positive gains), got {a.tolist()}")
    if np.any(a > MAX_GAIN):
        raise InputError(f"{what} must all be at most {MAX_GAIN:g} (products of such gains overflow to a NaN "
                         f"command), got {a.tolist()}")
    return a


#: The largest gain a gains file or a controller takes (the GA's box ends at 100; a gain of 1e300 makes the
#: command inf * 0 = NaN).
MAX_GAIN = 1e6


def _all_numbers(values) -> bool:
    """True if values is a number, a numeric (not boolean) array, or nested lists/tuples of those."""
    import numbers
    if isinstance(values, np.ndarray):
        return values.dtype.kind in "iuf" or (values.dtype.kind == "O" and all(_all_numbers(v) for v in values.flat))
    if isinstance(values, (list, tuple)):
        return all(_all_numbers(v) for v in values)
    return isinstance(values, numbers.Real) and not isinstance(values, (bool, np.bool_))


def load_gains_file(path: str | Path) -> dict:
    """Read and validate a gains JSON file. Returns {"k": (8,), "position": (4,) or None, "c": (8,) or None,
    "integral": (6,) ki of phi, theta, psi, z, x, y in 1/s (the file's "integral_gains", integral
    back-stepping) or None, "raw": the parsed JSON}. Raises InputError naming the file and the problem."""
    from mjquad.io import check_input_file
    p = check_input_file(path, "gains file", 'a JSON file with "k": [k1..k8]')
    try:
        raw = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"gains file '{p}' is not valid JSON: {exc}") from None
    return gains_mapping(raw, f"gains file '{p}'")


def gains_mapping(raw, what: str = "gains") -> dict:
    """Validate the parsed content of a gains file (a mapping with "k" and optionally "position", "c",
    "integral_gains", "integral_rates") -> the dict of :func:`load_gains_file`. ``what`` names the source in
    the messages. Raises InputError."""
    from collections.abc import Mapping
    if not isinstance(raw, Mapping) or "k" not in raw:
        raise InputError(f"{what} must be a JSON object with key \"k\": [k1..k8], got {type(raw).__name__}")
    raw = dict(raw)
    out = {"k": check_gains(raw["k"], 8, f"{what}: \"k\""), "raw": raw, "position": None, "c": None,
           "integral": None}
    if raw.get("integral_gains") is not None:
        out["integral"] = check_integral(raw["integral_gains"], f"{what}: \"integral_gains\"")
        if out["integral"].ndim != 1:
            raise InputError(f"{what}: \"integral_gains\" must be 6 numbers, not a batch")
    if raw.get("integral_rates") is not None:     # written beside integral_gains by the integral GA
        check_gains(raw["integral_rates"], 4, f"{what}: \"integral_rates\"")
    if raw.get("position") is not None:
        out["position"] = check_gains(raw["position"], 4, f"{what}: \"position\"")
    if raw.get("c") is not None:
        out["c"] = check_gains(raw["c"], 8, f"{what}: \"c\"")
    return out

