#!/usr/bin/env python
"""Evaluate a policy on an environment: python scripts/evaluate_policy.py --help (mjquad.apps.evaluate_policy)."""
import sys

from mjquad.apps.cli import launch


def main(argv=None):
    return launch("evaluate_policy", argv)


if __name__ == "__main__":
    sys.exit(main())
