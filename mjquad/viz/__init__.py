"""Plots and offscreen videos of flight logs (never imported by the loop)."""
