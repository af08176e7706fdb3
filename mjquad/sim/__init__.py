"""The closed loop, its log, its failure rules and the metrics computed from the log."""
from mjquad.sim.failure import Limits
from mjquad.sim.log import STATUS_CRASHED, STATUS_DIVERGED, STATUS_OK, FlightLog
from mjquad.sim.loop import control_substeps, simulate
from mjquad.sim.metrics import flight_metrics

__all__ = ["STATUS_CRASHED", "STATUS_DIVERGED", "STATUS_OK", "FlightLog", "Limits", "control_substeps",
           "flight_metrics", "simulate"]
