#!/usr/bin/env python
"""The paper's comparisons and a robustness study -> DIR/report.md, figures, results.json (see --help)."""
import sys

from mjquad.apps.compare import main

if __name__ == "__main__":
    sys.exit(main())
