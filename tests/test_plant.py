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


def _point_jacobian_fd(robot, frame: str, c: np.ndarray, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """d/dq of the world position of point ``c`` (frame coordinates) of ``frame``, by central differences."""
    import pinocchio as pin

    fid = robot.frame_id(frame)

    def p(qq):
        pin.framesForwardKinematics(robot.model, robot.data, qq)
        return robot.data.oMf[fid].act(c)

    J = np.zeros((3, robot.nq))
    for i in range(robot.nq):
        dq = np.zeros(robot.nq)
        dq[i] = h
        J[:, i] = (p(q + dq) - p(q - dq)) / (2 * h)
    return J


def test_payload_com_offset_is_a_point_mass_there(panda, rng):
    """A payload m at c (frame coordinates) adds m J_cᵀJ_c to M and m J_cᵀ(0, 0, 9.81) to g, with
    J_c the point's Jacobian by finite differences of the forward kinematics (not of the inertias)."""
    m, c, frame = 1.5, np.array([0.03, -0.02, 0.04]), "panda_hand_tcp"
    plant = Plant(panda, payload_mass=m, payload_frame=frame, payload_com=c)
    at_origin = Plant(panda, payload_mass=m, payload_frame=frame)
    g0 = np.array([0.0, 0.0, 9.81])
    for _ in range(3):
        q = panda.random_configuration(rng)
        Jc = _point_jacobian_fd(panda, frame, c, q)
        np.testing.assert_allclose(plant.robot.mass_matrix(q) - panda.mass_matrix(q), m * Jc.T @ Jc, atol=1e-8)
        np.testing.assert_allclose(plant.robot.gravity(q) - panda.gravity(q), m * Jc.T @ g0, atol=1e-7)
        # the offset matters: 5 cm moves the torques by more than the check's tolerance
        assert np.abs(plant.robot.gravity(q) - at_origin.robot.gravity(q)).max() > 1e-3


def test_payload_com_must_be_three_finite_numbers(rpr):
    with pytest.raises(ShapeError, match="payload_com must be three numbers"):
        Plant(rpr, payload_mass=1.0, payload_frame="ee", payload_com=[0.0, 0.1])
    with pytest.raises(ValueError, match="payload_com must be finite"):
        Plant(rpr, payload_mass=1.0, payload_frame="ee", payload_com=[0.0, np.nan, 0.0])
