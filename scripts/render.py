#!/usr/bin/env python
"""render: python scripts/render.py --help. All logic lives in mjquad.apps.render."""
import sys

from mjquad.apps.render import main

if __name__ == "__main__":
    sys.exit(main())
