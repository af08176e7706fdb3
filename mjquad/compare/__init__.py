"""The paper's comparisons, reproduced on the MuJoCo plant (issue 7; scripts/compare.py).

    python scripts/compare.py [--out DIR] [--quick] [--workers N] [--scheduler ADDR] [--gains FILE]

- :mod:`~mjquad.compare.jobs`: picklable flight jobs (batches of vehicles, each with its own gains,
  plant perturbation and seeded disturbance), run through any ``concurrent.futures.Executor``.
- :mod:`~mjquad.compare.robust`: the robustness conditions, their seeded draws, scores and statistics.
- :mod:`~mjquad.compare.study`: which jobs make the study, and the tables made from their results.
- :mod:`~mjquad.compare.verdict`: margins and verdicts on the two claims, computed from the numbers.
- :mod:`~mjquad.compare.figures`, :mod:`~mjquad.compare.report`: the PNGs, the video, report.md (a pure
  function of results.json).
- :mod:`~mjquad.compare.cli`: the command line.
"""
from mjquad.compare.cli import main

__all__ = ["main"]
