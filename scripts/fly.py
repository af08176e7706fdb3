#!/usr/bin/env python
"""Fly the quadcopter: python scripts/fly.py --help. All logic lives in mjquad.flight."""
import sys

from mjquad.flight import main

if __name__ == "__main__":
    sys.exit(main())
