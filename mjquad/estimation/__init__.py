"""Estimators: the public contract (:class:`Estimator`, :class:`Estimate`) and the built-ins, named in a
registry for the command line (``--estimator``).

    ekf             error-state EKF fusing the IMU with motion capture (mjquad.estimation.ekf)
    complementary   Mahony attitude filter and a third-order position observer (mjquad.estimation.complementary)
    truth           the controller flies on the true state; the sensors are still simulated and logged

Register your own with ``register("name", factory)``, a callable ``factory(sensors, params) -> Estimator``
(a class taking (SensorModel, QuadParams) is one); ``--estimator module:Class`` builds one the same way.
"""
from mjquad.errors import InputError
from mjquad.estimation.complementary import ComplementaryFilter
from mjquad.estimation.contract import Estimate, Estimator, EstimatorError, TruthEstimator, check_estimator
from mjquad.estimation.ekf import ErrorStateEKF
from mjquad.registry import Registry

#: Registry of the command line's --estimator values: name -> factory(sensors, params).
ESTIMATORS: Registry = Registry("estimator", {"ekf": ErrorStateEKF, "complementary": ComplementaryFilter,
                                              "truth": TruthEstimator})
register = ESTIMATORS.register


def make_estimator(name, sensors, params=None) -> Estimator:
    """An estimator from a registered name or 'module:Class' (built as factory(sensors, params)); an object
    with the contract's members passes through. InputError naming what is wrong."""
    if not isinstance(name, str):
        check_estimator(name)
        return name
    if ":" in name:
        from mjquad.registry import load_object
        factory = load_object(name)
    else:
        factory = ESTIMATORS.get(name)
    try:
        est = factory(sensors, params)
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - the user's constructor: one line naming it
        raise EstimatorError(f"estimator {name!r}: building it as {getattr(factory, '__name__', factory)}(sensors, "
                             f"params) raised {type(exc).__name__}: {exc}") from exc
    check_estimator(est)
    return est


__all__ = ["ESTIMATORS", "ComplementaryFilter", "ErrorStateEKF", "Estimate", "Estimator", "EstimatorError",
           "TruthEstimator", "check_estimator", "make_estimator", "register"]
