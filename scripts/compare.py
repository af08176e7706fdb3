#!/usr/bin/env python
"""The paper's comparisons and a robustness study -> DIR/report.md, figures, results.json (see --help)."""
import sys

from mjquad.apps.cli import launch


def main(argv=None):
    return launch("compare", argv)


if __name__ == "__main__":
    sys.exit(main())
