#!/usr/bin/env python
"""bench: python scripts/bench.py --help. All logic lives in mjquad.apps.bench."""
import sys

from mjquad.apps.cli import launch


def main(argv=None):
    return launch("bench", argv)


if __name__ == "__main__":
    sys.exit(main())
