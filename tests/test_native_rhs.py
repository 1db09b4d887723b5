"""The fused native closed-loop right-hand side (AdaptiveController.closed_loop_rhs) against the Python one.

The fused call must give the simulator's Python right-hand side (controller.rates, then
plant.acceleration) bit for bit, and be refused where it does not apply. The native plant's
ABA must be pin.aba's bit for bit (checked here, not at run time). Skipped when the extension
is not built, unless RAC_REQUIRE_NATIVE=1.
"""

import os

import numpy as np
import pinocchio as pin
import pytest

from rac import _native
from rac.controllers import AdaptiveController
from rac.errors import SingularJacobianError
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.robot.dynamics import RigidBodyDynamics
from rac.robot.regressor import PinocchioRegressor
from rac.sim import PinocchioPlant, drivers, simulate
from rac.task.objectives import Quadratic
from rac.task.tasks import Pose, Position
from rac.task.trajectories import Circle, Fixed

if not _native.available() and os.environ.get("RAC_REQUIRE_NATIVE") == "1":
    raise RuntimeError(f"RAC_REQUIRE_NATIVE=1 but {_native.IMPORT_ERROR}")
pytestmark = [pytest.mark.skipif(not _native.available(), reason=_native.IMPORT_ERROR or "native step not built"),
              pytest.mark.filterwarnings("ignore::rac.errors.EffortLimitWarning")]

Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


def _panda(panda, kind="position", backend="native"):
    task = (Pose if kind == "pose" else Position)(panda, "panda_hand_tcp")
    x0 = task.value(Q0)
    if kind == "pose":
        path = Fixed(pin.SE3(pin.exp3(np.array([0.05, -0.02, 0.03])) @ x0.rotation, x0.translation + 0.02))
    else:
        path = Circle(center=tuple(x0 - [0.05, 0, 0]), radius=0.05, period=3.0)
    reg = PinocchioRegressor(panda)
    return AdaptiveController(task, path, reg, K_r=20.0, Gamma_inv=0.5, gamma=5.0, lam=-0.8,
                              objective=Quadratic(Q0, 1.0), theta_hat0=0.9 * reg.parameters_of(panda), backend=backend)


def _dynamics(plant):
    """The plant's description as a plain rigid body (what the simulators offer the hook)."""
    describe = getattr(plant, "rigid_body_dynamics", None)
    if describe is not None:
        return describe()
    return RigidBodyDynamics(plant.model, plant.model.createData(), np.asarray(plant.friction, dtype=float))


def _fused(ctrl, plant):
    return ctrl.closed_loop_rhs(_dynamics(plant))


def _python_rhs(ctrl, plant, t, y):
    n = ctrl.n
    q, qd, th = y[:n], y[n:2 * n], y[2 * n:]
    tau, thd = ctrl.rates(t, q, qd, th)
    return np.concatenate([qd, plant.acceleration(t, q, qd, tau), thd])


def _states(ctrl, plant, rng, k=5):
    n = ctrl.n
    for _ in range(k):
        q = plant.robot.random_configuration(rng) if ctrl.robot.name != "panda" else Q0 + 0.2 * rng.standard_normal(n)
        yield float(rng.uniform(0, 5)), np.concatenate([q, rng.standard_normal(n), ctrl.theta_hat0 *
                                                        (1 + 0.1 * rng.standard_normal(ctrl.p))])


@pytest.mark.parametrize("kind", ["position", "pose"])
def test_fused_rhs_is_the_python_rhs_bit_for_bit(panda, kind, rng):
    ctrl = _panda(panda, kind)
    # a plant unlike the controller's model: payload, friction, armature (all in the fused call)
    plant = PinocchioPlant(panda, payload_mass=0.7, friction=np.linspace(0.1, 0.7, 7), armature=0.05)
    f = _fused(ctrl, plant)
    assert f is not None
    for t, y in _states(ctrl, plant, rng):
        ydot = np.empty_like(y)
        assert f(t, y, ydot) == 0
        expected = _python_rhs(ctrl, plant, t, y)
        assert np.array_equal(ydot, expected), np.abs(ydot - expected).max()


def test_fused_rhs_on_the_paper_arm_and_its_failures(rng):
    ctrl, plant, q0 = build_adaptive(PaperConfig())
    ctrl.set_backend("native")
    f = _fused(ctrl, plant)
    assert f is not None
    for t, y in _states(ctrl, plant, rng):
        ydot = np.empty_like(y)
        assert f(t, y, ydot) == 0 and np.array_equal(ydot, _python_rhs(ctrl, plant, t, y))
    y = np.concatenate([q0, np.zeros(3), ctrl.theta_hat0])
    bad = y.copy()
    bad[4] = np.nan
    assert f(0.0, bad, np.empty_like(y)) != 0  # non-finite state: left to the Python path, which raises
    assert f(0.0, y[:-1], np.empty(y.size - 1)) != 0  # wrong size


def test_fused_rhs_is_refused_where_it_does_not_apply(panda):
    plain = _dynamics(PinocchioPlant(panda))
    assert _panda(panda, backend="python").closed_loop_rhs(plain) is None  # not native
    ctrl = _panda(panda)
    assert ctrl.closed_loop_rhs(plain) is not None
    ctrl.rates = lambda *a: AdaptiveController.rates(ctrl, *a)  # an instance's own rates are called as such
    assert ctrl.closed_loop_rhs(plain) is None

    class Own(AdaptiveController):
        def rates(self, t, q, qd, theta_hat):
            return super().rates(t, q, qd, theta_hat)

    sub = _panda(panda)
    sub.__class__ = Own
    assert sub.closed_loop_rhs(plain) is None
    ball = pin.Model()  # a plant whose model the core cannot take
    ball.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    assert _panda(panda).closed_loop_rhs(RigidBodyDynamics(ball, ball.createData(), np.zeros(3))) is None


@pytest.mark.parametrize("name", ["panda", "rpr"])
def test_the_native_plant_is_pin_aba_bit_for_bit(panda, name, rng):
    """The fused call's plant (ABA on the plant's model under τ − f q̇, armature included) gives
    pin.aba's q̈ bit for bit on random states: the check that once ran at every set-up."""
    if name == "panda":
        ctrl = _panda(panda)
        plant = PinocchioPlant(panda, payload_mass=0.7, friction=np.linspace(0.1, 0.7, 7), armature=0.05)
    else:
        ctrl, plant, _ = build_adaptive(PaperConfig())
        ctrl.set_backend("native")
    dyn = _dynamics(plant)
    assert ctrl.closed_loop_rhs(dyn) is not None
    core, n = ctrl._native.core, ctrl.n
    qdd = np.empty(n)
    for _ in range(10):
        q = plant.robot.random_configuration(rng)
        qd, tau = 3.0 * rng.standard_normal((2, n))
        assert core.plant_acceleration(q, qd, tau, qdd) == 0
        expected = pin.aba(dyn.model, dyn.data, q, qd, tau - dyn.friction * qd)
        assert np.array_equal(qdd, expected), np.abs(qdd - expected).max()
        assert np.array_equal(qdd, plant.acceleration(0.0, q, qd, tau))


@pytest.mark.parametrize("method", ["LSODA", "rk4"])
def test_simulate_with_the_fused_rhs_is_the_python_run(monkeypatch, method):
    cfg = PaperConfig()
    ctrl, plant, q0 = build_adaptive(cfg)
    ctrl.set_backend("native")
    kw = dict(duration=0.5, output_period=cfg.output_period, method=method, rtol=cfg.rtol, atol=cfg.atol, substeps=2)
    fused = simulate(ctrl, plant, q0, **kw)
    assert fused.info["native_rhs"] is True
    monkeypatch.setattr(drivers, "_fused_rhs", lambda controller, plant: None)
    ref = simulate(ctrl, plant, q0, **kw)
    assert ref.info["native_rhs"] is False
    assert fused.info["rhs_evaluations"] == ref.info["rhs_evaluations"]
    for name in ("q", "qd", "tau", "theta_hat", "e"):
        assert np.array_equal(getattr(fused, name), getattr(ref, name)), name


def test_a_failure_inside_the_fused_rhs_is_the_python_paths_error(panda, monkeypatch):
    reg = PinocchioRegressor(panda)
    task = Position(panda, "panda_hand_tcp")
    ctrl = AdaptiveController(task, Fixed(task.value(Q0)), reg, K_r=20.0, Gamma_inv=0.5, gamma=5.0, lam=-1.0,
                              min_singular_value=10.0, theta_hat0=reg.parameters_of(panda), backend="native")
    plant = PinocchioPlant(panda)
    f = _fused(ctrl, plant)
    assert f is not None
    y = np.concatenate([Q0, np.zeros(7), ctrl.theta_hat0])
    assert f(0.0, y, np.empty_like(y)) == _native.Code.SINGULAR  # σ_min(J) < 10
    with pytest.raises(SingularJacobianError):
        _python_rhs(ctrl, plant, 0.0, y)


def test_a_refused_fused_call_falls_back_to_the_python_rhs(monkeypatch):
    cfg = PaperConfig()
    ctrl, plant, q0 = build_adaptive(cfg)
    ctrl.set_backend("native")
    kw = dict(duration=0.2, output_period=cfg.output_period, rtol=cfg.rtol, atol=cfg.atol)
    ref = simulate(ctrl, plant, q0, **kw)
    calls = []

    def refusing(controller, plant):
        def f(t, y, ydot):
            calls.append(t)
            return 1
        return f

    monkeypatch.setattr(drivers, "_fused_rhs", refusing)
    res = simulate(ctrl, plant, q0, **kw)
    assert len(calls) == res.info["rhs_evaluations"] > 0
    assert np.array_equal(res.q, ref.q) and np.array_equal(res.theta_hat, ref.theta_hat)
