"""Shared command-line helpers: an argument parser whose errors are one line (exit code 2) and whose
--help shows the defaults."""
from __future__ import annotations

import argparse
import sys


class _DefaultsFormatter(argparse.HelpFormatter):
    """Append "(default: X)" to an option's help unless it already says it or there is no default."""

    def _get_help_string(self, action):
        text = action.help or ""
        if ("default" in text or action.default in (None, False, argparse.SUPPRESS)
                or action.option_strings == []):
            return text
        return f"{text} (default: %(default)s)"


class ArgumentParser(argparse.ArgumentParser):
    """argparse with a one-line error (what was wrong, and where to look) instead of the usage block."""

    def __init__(self, *args, **kwargs):
        kwargs["formatter_class"] = _DefaultsFormatter
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        sys.exit(2)
