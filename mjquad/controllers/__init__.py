"""Controllers: one contract, ``compute(t, X, ref) -> U``, batch dimension first."""
from mjquad.controllers.backstepping import BacksteppingController
from mjquad.controllers.base import Controller
from mjquad.controllers.feedback_linearization import IOFLController

#: Registry of the command line's --controller values.
CONTROLLERS = {"backstepping": BacksteppingController, "iofl": IOFLController}

__all__ = ["CONTROLLERS", "BacksteppingController", "Controller", "IOFLController"]
