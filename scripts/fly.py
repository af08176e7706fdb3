#!/usr/bin/env python
"""Fly the quadcopter: python scripts/fly.py --help. All logic lives in mjquad.apps.fly."""
import sys

from mjquad.apps.cli import launch


def main(argv=None):
    return launch("fly", argv)


if __name__ == "__main__":
    sys.exit(main())
