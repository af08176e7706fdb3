#!/usr/bin/env python
"""tune: python scripts/tune.py --help. All logic lives in mjquad.apps.tune."""
import sys

from mjquad.apps.tune import main

if __name__ == "__main__":
    sys.exit(main())
