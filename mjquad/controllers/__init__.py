"""Controllers: the public contract (:class:`Controller`, :class:`Command`, :class:`Applied`) and the
built-in back-stepping and IOFL controllers, with a registry of names for the command line.

Register your own with ``register("name", MyController)`` (a class, or any callable building a controller
from keyword options); ``fly.py --controller module:Class`` loads one without registering it.
"""
from mjquad.controllers.backstepping import BacksteppingController
from mjquad.controllers.base import CompiledController
from mjquad.controllers.contract import Applied, Command, Controller
from mjquad.controllers.feedback_linearization import IOFLController
from mjquad.controllers.integral_backstepping import IntegralBacksteppingController
from mjquad.controllers.lqr import LQRController
from mjquad.controllers.se3 import SE3Controller
from mjquad.registry import Registry

#: Registry of the command line's --controller values: name -> class.
CONTROLLERS: Registry = Registry("controller", {"backstepping": BacksteppingController, "iofl": IOFLController,
                                                "integral-backstepping": IntegralBacksteppingController,
                                                "lqr": LQRController, "se3": SE3Controller})
register = CONTROLLERS.register

__all__ = ["CONTROLLERS", "Applied", "BacksteppingController", "Command", "CompiledController", "Controller",
           "IOFLController", "IntegralBacksteppingController", "LQRController",
           "SE3Controller", "register"]
