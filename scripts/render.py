#!/usr/bin/env python
"""render: python scripts/render.py --help. All logic lives in mjquad.apps.render."""
import sys

from mjquad.apps.cli import launch


def main(argv=None):
    return launch("render", argv)


if __name__ == "__main__":
    sys.exit(main())
