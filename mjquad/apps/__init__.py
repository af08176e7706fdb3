"""The commands (fly, tune, compare, crosscheck, render, bench): scripts/ are three-line shims over these."""
