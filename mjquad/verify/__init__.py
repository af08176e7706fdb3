"""Verification of the analytic models against MuJoCo (the cross-check)."""
