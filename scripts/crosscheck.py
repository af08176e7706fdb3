#!/usr/bin/env python
"""crosscheck: python scripts/crosscheck.py --help. All logic lives in mjquad.apps.crosscheck."""
import sys

from mjquad.apps.cli import launch


def main(argv=None):
    return launch("crosscheck", argv)


if __name__ == "__main__":
    sys.exit(main())
