import numpy as np
import pytest

from rac.errors import ShapeError
from rac.robot.rpr import theta_from_masses, theta_from_robot
from rac.sim import PinocchioPlant as Plant


def test_plant_is_aba_with_friction_and_disturbance(rpr, rng):
    dist = lambda t, q, qd: np.array([0.1, -0.2, 0.3]) * t
    plant = Plant(rpr, friction=[0.5, 1.0, 2.0], disturbance=dist)
    q, qd, tau = np.array([0.3, 0.5, -0.4]), rng.standard_normal(3), rng.standard_normal(3)
    qdd = plant.acceleration(2.0, q, qd, tau)
    M = rpr.mass_matrix(q)
    C = rpr.coriolis_matrix(q, qd)
    np.testing.assert_allclose(M @ qdd + C @ qd, tau - np.array([0.5, 1.0, 2.0]) * qd + dist(2.0, q, qd), atol=1e-10)


def test_plant_is_a_copy(rpr):
    plant = Plant(rpr, payload_mass=1.0, payload_frame="ee")
    assert plant.model is not rpr.model
    np.testing.assert_allclose(theta_from_robot(plant.robot), theta_from_masses(mL=6.0), atol=1e-12)
    np.testing.assert_allclose(theta_from_robot(rpr), theta_from_masses(), atol=1e-12)


def test_bad_disturbance_shape(rpr):
    plant = Plant(rpr, disturbance=lambda t, q, qd: np.zeros(2))
    with pytest.raises(ShapeError, match="disturbance"):
        plant.acceleration(0.0, np.array([0, 0.5, 0]), np.zeros(3), np.zeros(3))


def test_payload_cannot_make_mass_negative(rpr):
    with pytest.raises(ValueError, match="non-positive mass"):
        Plant(rpr, payload_mass=-10.0, payload_frame="ee")
