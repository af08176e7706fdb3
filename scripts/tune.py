#!/usr/bin/env python
"""tune: python scripts/tune.py --help. All logic lives in mjquad.apps.tune."""
import sys

from mjquad.apps.cli import launch


def main(argv=None):
    return launch("tune", argv)


if __name__ == "__main__":
    sys.exit(main())
