"""The identified model as files: the MJCF (the starting spec with the identified values, a header saying
what was identified from which flights) and the JSON of every parameter with its confidence interval."""
from __future__ import annotations

import math

from mjquad.identification.identify import Identification

HEADER = """<!-- {name}: a Crazyflie 2.1 identified from real flights by scripts/identify.py (mujoco.sysid).
     Written by mjquad {version}; command: {command}
     Started from {start}; mass {mass:g} kg kept (the flights see thrust over mass only).
     Training flights ({n}): {flights}{inherited}
     Identified (value +- 95 % confidence half-width; the JSON beside this file has every number):
{table}
     Conventions as the starting model's (docs/guide/airframes.md "Fly your own MJCF"; mjquad.vehicle.thrustmap): ctrl = thrust
     in N on sites m1..m4; the numeric mjquad_thrust_map maps the logged PWM and battery voltage to it:
     v_ref gamma a b c g1 g2 g3 g4, x = PWM/65535 (Vbat/v_ref)^gamma, T_i = g_i (a x^2 + b x + c) N; motor lag
     dynprm[0] (filterexact), transport delay = the actuator delay (MuJoCo's history buffer). -->
"""


def _fmt(v: float) -> str:
    return "inf" if not math.isfinite(v) else f"{v:.4g}"


def mjcf_text(ident: Identification, *, name: str, version: str, command: str, start: str,
              inherited: tuple[str, ...] = ()) -> str:
    """The identified MJCF with its header. ``inherited``: the training flights of the starting model (its
    header's) when what it identified is kept (``stages=("thrust",)``): they are training flights of the
    result too, listed after this fit's own."""
    spec = ident.spec.copy()
    spec.modelname = name
    rows = []
    for e in ident.estimates:
        if e.stage == "kept":
            rows.append(f"       {e.name} = {_fmt(e.value)} {e.unit} (kept from the starting model)")
            continue
        bound = " (at its bound)" if _at_bound(e) else ""
        rows.append(f"       {e.name} = {_fmt(e.value)} +- {_fmt(e.ci95)} {e.unit}{bound}")
    own = [_short(f) for f in ident.flights]
    kept = [f for f in dict.fromkeys(inherited) if f not in own]
    note = (f"\n     (this fit's: the first {len(own)}; the parameters kept from {start} were identified from "
            f"{', '.join(inherited)})") if inherited else ""
    head = HEADER.format(name=name, version=version, command=command.replace("--", "- -"), start=start,
                         mass=ident.mass, n=len(own) + len(kept), flights=", ".join(own + kept), inherited=note,
                         table="\n".join(rows))
    return head + spec.to_xml()


def training_flights(text: str) -> tuple[str, ...] | None:
    """The names of the flights an MJCF written by :func:`mjcf_text` was identified from (its header's
    "Training flights (n): a, b, ..." line), or None for a file without that header."""
    import re
    head = text.split("-->", 1)[0] if text.lstrip().startswith("<!--") else ""
    m = re.search(r"Training flights \((\d+)\): ([^\n]*)", head)
    if not m:
        return None
    names = tuple(n.strip() for n in m.group(2).split(",") if n.strip())
    return names if len(names) == int(m.group(1)) else None


def _short(path: str) -> str:
    from pathlib import Path
    n = Path(path).name
    for s in (".gz", ".csv"):
        n = n[: -len(s)] if n.endswith(s) else n
    return n


def _at_bound(e) -> bool:
    if e.stage == "kept":
        return False
    span = max(e.hi - e.lo, 1e-300)
    return min(e.value - e.lo, e.hi - e.value) <= 1e-3 * span


def json_record(ident: Identification, *, model_path: str, start: str, provenance: dict,
                inherited: tuple[str, ...] = ()) -> dict:
    """The JSON beside the MJCF; ``inherited`` as :func:`mjcf_text`'s (``inherited_training_flights``)."""
    c = ident.config
    return {
        "model": model_path,
        "start_model": start,
        "parameters": {e.name: {"value": e.value, "ci95": e.ci95 if math.isfinite(e.ci95) else None,
                                "unit": e.unit, "start": e.start, "bounds": [e.lo, e.hi], "at_bound": _at_bound(e),
                                "stage": e.stage, "description": e.doc} for e in ident.estimates},
        "fixed": {"mass_kg": ident.mass},
        "flights": ident.flights,
        "inherited_training_flights": list(inherited),
        "stages": [{"name": s.name, "residuals": s.residuals, "cost_start": s.cost_start, "cost_end": s.cost_end,
                    "iterations": s.iterations, "evaluations": s.evaluations, **s.extra} for s in ident.stages],
        "config": {"force_knobs": list(c.force_knobs), "window_knobs": list(c.window_knobs), "window_s": c.window,
                   "stride_s": c.stride, "sample_s": c.sample, "force_every_rows": c.force_every,
                   "max_iters": c.max_iters, "stages": list(c.stages),
                   "vicon_weight": c.vicon_weight},
        "provenance": provenance,
    }
