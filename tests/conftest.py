"""Shared pytest fixtures (import nothing from this file: pytest injects the fixtures by name)."""
import pytest

from mjquad.vehicle.params import QuadParams


@pytest.fixture(scope="session")
def params() -> QuadParams:
    """The default vehicle, read from assets/quadrotor.xml (frozen, so safe to share)."""
    return QuadParams.from_mjcf()
