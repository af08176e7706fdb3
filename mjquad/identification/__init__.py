"""Identification of a thrust-motor quadrotor MJCF from real flights with mujoco.sysid: the replay of logged
PWM (replay), the parameters (knobs), the problems (problem), the two-stage fit (identify), the files
(mjcf), synthetic flights for oracles (synthetic)."""

#: the identification's two stages, in the order they run (:mod:`mjquad.identification.identify`)
STAGES = ("thrust", "rotation")
