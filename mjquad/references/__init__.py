"""References: signals with derivatives, trajectories, and the named scenarios (a registry)."""
from mjquad.references.scenarios import (
                                         DEFAULT_SCENARIO,
                                         SCENARIOS,
                                         Scenario,
                                         get_scenario,
                                         register,
                                         scenario_names,
                                         state_at,
)
from mjquad.references.signals import (
                                         HOVER_HEIGHT,
                                         ChannelReference,
                                         Circle,
                                         Constant,
                                         Figure8,
                                         Helix,
                                         Ramp,
                                         Reference,
                                         Signal,
                                         Sinusoid,
                                         Step,
)

__all__ = ["DEFAULT_SCENARIO", "HOVER_HEIGHT", "SCENARIOS", "ChannelReference", "Circle", "Constant", "Figure8",
           "Helix", "Ramp", "Reference", "Scenario", "Signal", "Sinusoid", "Step", "get_scenario", "register",
           "scenario_names", "state_at"]
