"""Gain tuning: the genetic algorithm on the ISE cost and the fuzzy gain scheduler (MODEL_AND_CONTROL.md §6, §7)."""
