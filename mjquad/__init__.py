"""mjquad: a MuJoCo-physics quadcopter laboratory.

Back-stepping and input-output feedback-linearisation control of the quadcopter of "Back-stepping control
of a quadcopter: a comparison between two different methods of gain tuning", with the paper's errata
fixed (see docs/MODEL_AND_CONTROL.md), GA and fuzzy gain tuning, and an analytic model cross-checked
against MuJoCo.
"""
from pathlib import Path

__version__ = "0.1.0"

#: The default vehicle, the one source of physical truth.
DEFAULT_MODEL = Path(__file__).resolve().parent.parent / "assets" / "quadrotor.xml"
