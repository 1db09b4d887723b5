import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("mujoco")

from pages import si_value, table  # noqa: E402

import rac  # noqa: E402
from rac.errors import PlantMismatchError, PlantOptionError, RobotLoadError  # noqa: E402
from rac.robot import Robot, load_robot  # noqa: E402
from rac.sim import PinocchioPlant, simulate_sampled  # noqa: E402
from rac.sim.mujoco_plant import MuJoCoPlant  # noqa: E402

Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


def _agreement(check: str) -> float:
    """The bound docs/real-arms.md publishes for one of its plant-agreement checks."""
    return si_value(table("real-arms", "check", "agreement").cell(check, "agreement"))


def test_compiled_model_has_pinocchios_dynamics(panda, rng):
    """M, C q̇ + g and g of MuJoCo's compile agree with Pinocchio's (with payload and armature)
    at states other than the load-time check's."""
    plant = MuJoCoPlant(panda, payload_mass=1.0, payload_frame="panda_hand_tcp", armature=0.1)
    ref = PinocchioPlant(panda, payload_mass=1.0, payload_frame="panda_hand_tcp", armature=0.1).robot
    assert max(plant.check_errors.values()) < 1e-12
    for _ in range(3):
        q, qd = panda.random_configuration(rng), rng.normal(size=7)
        M, bias, g = plant.rigid_body_terms(q, qd)
        np.testing.assert_allclose(M, ref.mass_matrix(q), atol=1e-12)
        np.testing.assert_allclose(bias, ref.coriolis_matrix(q, qd) @ qd + ref.gravity(q), atol=1e-10)
        np.testing.assert_allclose(g, ref.gravity(q), atol=1e-10)
    # the payload really is there: 1 kg more than the URDF's M
    assert np.abs(M - panda.mass_matrix(q)).max() > 0.1 * 0.01


@pytest.mark.parametrize("name", ["ur5", "kinova"])
def test_other_arms_compile_and_agree(name, request):
    plant = MuJoCoPlant(request.getfixturevalue(name), payload_mass=0.5)
    assert max(plant.check_errors.values()) < _agreement("M(q), C(q, q̇)q̇, g(q) at load time")  # 1e-12


def test_locked_joints_keep_their_pose():
    """A joint locked away from 0 (Panda's fingers open) is fixed in MuJoCo at the same pose."""
    robot = load_robot("panda", locked_joints={"panda_finger_joint1": 0.03, "panda_finger_joint2": 0.04})
    assert max(MuJoCoPlant(robot).check_errors.values()) < 1e-12


def test_refuses_a_model_that_differs_from_the_urdf(panda):
    """The check compares with the Pinocchio model: a model changed after loading is refused."""
    model = panda.model.copy()
    model.inertias[3] = pin.Inertia(model.inertias[3].mass * 1.5, model.inertias[3].lever, model.inertias[3].inertia)
    changed = Robot(model=model, data=model.createData(), name="panda", source="panda", urdf_path=panda.urdf_path)
    with pytest.raises(PlantMismatchError, match="disagrees with Pinocchio's on M"):
        MuJoCoPlant(changed)


def test_refuses_an_inertia_mujoco_cannot_hold(rpr):
    """RPR's rod has I_xx = 0: MuJoCo would rebalance it (balanceinertia), rac refuses instead."""
    with pytest.raises(RobotLoadError, match="positive eigenvalues"):
        MuJoCoPlant(rpr)


def test_bad_options(panda):
    with pytest.raises(PlantOptionError, match="payload_mass"):
        MuJoCoPlant(panda, payload_mass=-1.0)
    with pytest.raises(PlantOptionError, match="damping"):
        MuJoCoPlant(panda, damping=-0.1)
    with pytest.raises(PlantOptionError, match="integrator"):
        MuJoCoPlant(panda, integrator="leapfrog")


def test_damping_friction_armature(panda, rng):
    """The options act as (M + B) q̈ = τ - C q̇ - g - D q̇ - τ_f with |τ_f| ≤ f."""
    q, qd = Q0, rng.normal(size=7)
    tau = rng.normal(size=7)
    bare = MuJoCoPlant(panda)
    M, bias, g = bare.rigid_body_terms(q, qd)
    damped = MuJoCoPlant(panda, damping=0.5, armature=0.1)
    lhs = (M + 0.1 * np.eye(7)) @ damped.acceleration(0.0, q, qd, tau)
    np.testing.assert_allclose(lhs, tau - bias - 0.5 * qd, atol=1e-9)
    # Coulomb friction (a soft constraint in MuJoCo) nearly holds the arm against a net torque
    # below it: over 0.5 s it creeps less than 1 % of the way the frictionless arm falls
    moved = []
    for plant in (bare, MuJoCoPlant(panda, friction=0.5)):
        qk, qdk = q, np.zeros(7)
        for k in range(500):
            qk, qdk = plant.advance(k * 1e-3, qk, qdk, g + 0.2, 1e-3)
        moved.append(np.abs(qk - q).max())
    assert moved[0] > 1.0 and moved[1] < 0.01 * moved[0]


def _panda_controller(panda, theta_scale=0.8):
    task = rac.Position(panda, "panda_hand_tcp")
    traj = rac.Circle(center=tuple(task.value(Q0) - [0.1, 0.0, 0.0]), radius=0.1, period=4.0)
    reg = rac.PinocchioRegressor(panda)
    return rac.AdaptiveController(task, traj, reg, K_r=100 * panda.mass_matrix(Q0), Gamma_inv=0.02, gamma=10.0,
                                  lam=-1.0, objective=rac.Quadratic(Q0, 1.0),
                                  theta_hat0=theta_scale * reg.parameters_of(panda),
                                  weighting=rac.Saturated(rac.PaperWeighting(), 7.0))


def test_same_sampled_run_on_both_plants(panda):
    """The 1 kHz adaptive loop on MuJoCo (RK4, 10 sub-steps) and on the Pinocchio plant (RK4, 10
    sub-steps) agree to 1e-9 rad: both integrate the same dynamics by the same scheme under the held
    τ, so only round-off separates them. MuJoCo's semi-implicit Euler stays within 1e-4 rad."""
    ctrl = _panda_controller(panda)
    kw = dict(payload_mass=0.5, payload_frame="panda_hand_tcp")
    a = simulate_sampled(ctrl, MuJoCoPlant(panda, **kw), Q0, duration=1.0)
    b = simulate_sampled(ctrl, PinocchioPlant(panda, **kw), Q0, duration=1.0)
    c = simulate_sampled(ctrl, MuJoCoPlant(panda, integrator="Euler", **kw), Q0, duration=1.0)
    assert np.abs(b.q[-1] - b.q[0]).max() > 0.01  # the arm moved
    same, euler = _agreement("the same 1 kHz adaptive run"), _agreement("the same run with MuJoCo's")  # 1e-9, 1e-4
    np.testing.assert_allclose(a.q, b.q, atol=same)
    np.testing.assert_allclose(a.theta_hat, b.theta_hat, atol=same)
    np.testing.assert_allclose(c.q, b.q, atol=euler)
    assert np.abs(c.q - b.q).max() > same  # a different integrator does differ
    # V is known on both (no armature), and the plants' θ are the same
    np.testing.assert_allclose(a.theta_true, b.theta_true)


def test_torque_limits_on_mujoco(panda):
    plant = MuJoCoPlant(panda, torque_limits=True)
    plant.advance(0.0, Q0, np.zeros(7), np.full(7, 500.0), 1e-3)
    np.testing.assert_array_equal(plant.last_applied_torque, panda.model.effortLimit[:7])


def test_mass_matrix_and_queries_leave_the_stepping_state_alone(panda, rng):
    plant = MuJoCoPlant(panda, armature=0.1)
    q = panda.random_configuration(rng)
    np.testing.assert_allclose(plant.mass_matrix(q), plant.rigid_body_terms(q, np.zeros(7))[0], atol=1e-12)
    a = plant.advance(0.0, Q0, np.zeros(7), np.zeros(7), 1e-3)
    b = MuJoCoPlant(panda, armature=0.1)
    b.mass_matrix(q)
    b.acceleration(0.0, q, np.ones(7), np.ones(7))
    np.testing.assert_array_equal(b.advance(0.0, Q0, np.zeros(7), np.zeros(7), 1e-3)[0], a[0])


def test_continuous_simulate_on_mujoco_matches_pinocchio(panda):
    """The ODE driver uses the plant's acceleration(): MuJoCo's forward dynamics and ABA agree."""
    ctrl = _panda_controller(panda)
    a = rac.simulate(ctrl, MuJoCoPlant(panda, payload_mass=0.5, payload_frame="panda_hand_tcp"), Q0, duration=0.3)
    b = rac.simulate(ctrl, PinocchioPlant(panda, payload_mass=0.5, payload_frame="panda_hand_tcp"), Q0, duration=0.3)
    np.testing.assert_allclose(a.q, b.q, atol=1e-8)


def test_enforced_joint_limits_stop_the_joint(panda):
    """enforce_joint_limits keeps MuJoCo's hard stops: pushed against joint 4's upper limit
    (-0.0698 rad), the joint stays within a few mrad of it; without, it goes through."""
    q = Q0.copy()
    q[3] = -0.1
    ends = []
    for enforce in (False, True):
        plant = MuJoCoPlant(panda, enforce_joint_limits=enforce)
        g = plant.rigid_body_terms(q, np.zeros(7))[2]
        push = g.copy()
        push[3] += 5.0
        qk, qdk = q, np.zeros(7)
        for k in range(300):
            qk, qdk = plant.advance(k * 1e-3, qk, qdk, push, 1e-3)
        ends.append(qk[3])
    upper = panda.upper_limits[3]
    assert ends[0] > upper + 0.1
    assert ends[1] < upper + 0.01


def test_payload_com_offset_agrees_with_pinocchio(panda, rng):
    """A payload off the frame's origin (in the TCP frame's own, rotated axes) is placed where the
    Pinocchio plant puts it: MuJoCo's M, C q̇ + g and g agree with it, and differ from the same
    mass at the origin."""
    c = np.array([0.04, 0.0, -0.03])
    kw = dict(payload_mass=2.0, payload_frame="panda_hand_tcp")
    plant = MuJoCoPlant(panda, payload_com=c, **kw)
    ref = PinocchioPlant(panda, payload_com=c, **kw).robot
    origin = PinocchioPlant(panda, **kw).robot
    assert max(plant.check_errors.values()) < 1e-12
    assert plant.describe()["payload_com"] == c.tolist()
    for _ in range(3):
        q, qd = panda.random_configuration(rng), rng.normal(size=7)
        M, bias, g = plant.rigid_body_terms(q, qd)
        np.testing.assert_allclose(M, ref.mass_matrix(q), atol=1e-12)
        np.testing.assert_allclose(bias, ref.coriolis_matrix(q, qd) @ qd + ref.gravity(q), atol=1e-10)
        assert np.abs(g - origin.gravity(q)).max() > 1e-2
