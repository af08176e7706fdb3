"""The compare command (scripts/compare.py): the paper's comparisons and the robustness study."""
from mjquad.study.cli import main

__all__ = ["main"]
