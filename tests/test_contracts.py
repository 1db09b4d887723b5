"""The Controller and Plant contracts, complete: every built-in plant and controller has what the
drivers use, and the drivers use nothing else (issue 15).

* The harness: every built-in plant (PinocchioPlant, MuJoCoPlant, PlantWrapper) and controller
  (AdaptiveController, NiemeyerSlotineController, Limited, ControllerWrapper) declares the members
  of its interface; ``rigid_body_dynamics()`` is the plant's ``acceleration`` where it is not None;
  ``reset`` and ``last_applied_torque`` mean what the Plant docstring says.
* A plant that wraps a rate-limited plant honours the limit in ``simulate_sampled`` or is refused
  with a message that says what would be lost; ``simulate`` refuses it like the bare plant.
* A joint-space controller (p = 0) whose outputs carry no x, x_d, e runs through both simulators;
  a controller that sets only the documented attributes steps.
* The optional hooks (``closed_loop_rhs``, ``desired_rotation``) are what the drivers call, and
  ``rac/sim`` probes no private or declared attribute.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from rac.controllers import Controller, ControllerOutput, NiemeyerSlotineController
from rac.controllers.base import ControllerWrapper
from rac.controllers.saturation import Limited
from rac.errors import ArgumentError, LimitError
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.robot.dynamics import RigidBodyDynamics
from rac.robot.rpr import RPRRegressor, from_paper
from rac.sim import PinocchioPlant, Plant, PlantWrapper, SimulationResult, simulate, simulate_sampled
from rac.sim.limits import excursions_view, limit_excursions
from rac.task.tasks import PlanarPosition

ROOT = Path(__file__).resolve().parents[1]
Q0 = from_paper(np.asarray(PaperConfig().q0_paper, dtype=float))
Q_GOAL = Q0 + np.array([0.2, 0.1, -0.2])


# -- controllers written against the contract ------------------------------------------------------------------
class JointPD(Controller):
    """τ = K_p (q_goal − q) − K_d q̇: joint space, no task, no adaptation (p = 0); its outputs carry no
    x, x_d, e. It uses Controller.__init__."""

    def __init__(self, robot, q_goal, kp=100.0, kd=20.0):
        super().__init__(robot)
        self.q_goal, self.kp, self.kd = np.asarray(q_goal, dtype=float), kp, kd

    def evaluate(self, t, q, qd, theta_hat):
        tau = self.kp * (self.q_goal - q) - self.kd * qd
        return ControllerOutput(tau=tau, theta_hat_dot=np.zeros(0), signals={"tau_p": self.kp * (self.q_goal - q)})


class Minimal(Controller):
    """Sets only what rac/controllers/base.py's docstring lists: robot, n, p, theta_hat0."""

    def __init__(self, robot):
        self.robot, self.n, self.p = robot, robot.nq, 2
        self.theta_hat0 = np.array([1.0, -1.0])

    def evaluate(self, t, q, qd, theta_hat):
        return ControllerOutput(tau=-10.0 * qd - q, theta_hat_dot=np.array([0.5, 0.25]))


class Disturbed(PlantWrapper):
    """A wrapper that changes the dynamics: a constant disturbance torque."""

    def acceleration(self, t, q, qd, tau):
        return self.inner.acceleration(t, q, qd, tau + 0.1)


class DelegatingPlant(Plant):
    """A user's plant around another one, written without PlantWrapper: it forwards the dynamics only."""

    def __init__(self, inner):
        self.inner, self.n, self.robot, self.joint_names = inner, inner.n, inner.robot, inner.joint_names

    def acceleration(self, t, q, qd, tau):
        return self.inner.acceleration(t, q, qd, tau)

    def mass_matrix(self, q):
        return self.inner.mass_matrix(q)


class SteppingWrapper(DelegatingPlant):
    """The same, but advancing the inner plant (so its rate limit acts)."""

    def advance(self, t, q, qd, tau, dt):
        return self.inner.advance(t, q, qd, tau, dt)


class DeclaresRateLimit(DelegatingPlant):
    """A plant that says it limits the torque rate but keeps Plant's default advance."""

    @property
    def torque_rate_limit(self):
        return np.full(self.n, 50.0)


# -- the harness -------------------------------------------------------------------------------------------------
Q_PANDA = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


def _plant(name, panda):
    """The built-in plants, on Panda (MuJoCo's compiler refuses the RPR arm's flat inertias)."""
    if name == "mujoco":
        pytest.importorskip("mujoco")
        from rac.sim.mujoco_plant import MuJoCoPlant

        return MuJoCoPlant(panda, damping=0.1)
    return {
        "pinocchio": lambda: PinocchioPlant(panda, payload_mass=0.7, payload_frame="panda_hand_tcp",
                                            friction=np.linspace(0.1, 0.7, 7), armature=0.05),
        "pinocchio, limits": lambda: PinocchioPlant(panda, torque_limits=5.0),
        "pinocchio, disturbance": lambda: PinocchioPlant(panda, disturbance=lambda t, q, qd: 0.1 * qd),
        "wrapper": lambda: PlantWrapper(PinocchioPlant(panda, friction=0.3)),
        "wrapper, changed dynamics": lambda: Disturbed(PinocchioPlant(panda)),
    }[name]()


PLANTS = ["pinocchio", "pinocchio, limits", "pinocchio, disturbance", "mujoco", "wrapper", "wrapper, changed dynamics"]
FAST = {"pinocchio", "wrapper"}  # the plants whose dynamics are a plain description


@pytest.mark.parametrize("name", PLANTS)
def test_every_plant_declares_what_the_drivers_use(panda, name, rng):
    plant = _plant(name, panda)
    n = plant.n
    assert isinstance(plant, Plant) and n == 7 and list(plant.joint_names) == panda.joint_names
    assert plant.robot is not None and plant.substeps >= 1
    for lim in (plant.lower_limits, plant.upper_limits, plant.velocity_limits, plant.effort_limits):
        assert np.shape(lim) == (n,)
    assert plant.torque_rate_limit is None
    assert plant.limiter is None or plant.limiter.rate is None
    from rac.robot.regressor import PinocchioRegressor

    reg = PinocchioRegressor(panda)
    th = plant.true_parameters(reg)
    assert th is None or th.shape == (reg.n_params,)
    assert plant.true_parameters(None) is None  # a controller without a regressor
    # the fast path: a plain description of acceleration(), the same q̈ to 1e-12, or None
    dyn = plant.rigid_body_dynamics()
    assert (dyn is not None) == (name in FAST)
    if dyn is not None:
        assert isinstance(dyn, RigidBodyDynamics) and dyn.n == n
        f = dyn.acceleration_function()
        for _ in range(5):
            q, qd, tau = panda.random_configuration(rng), rng.standard_normal(n), 10 * rng.standard_normal(n)
            np.testing.assert_allclose(f(0.3, q, qd, tau), plant.acceleration(0.3, q, qd, tau), rtol=1e-12,
                                       atol=1e-12)
        assert dyn.fingerprint() == plant.rigid_body_dynamics().fingerprint()
    # reset and the torque applied: None after reset, the (saturated) torque after an advance
    plant.reset()
    assert plant.last_applied_torque is None
    tau = np.linspace(-8.0, 8.0, n)
    q, qd = plant.advance(0.0, Q_PANDA, np.zeros(n), tau, 1e-3)
    assert q.shape == qd.shape == (n,) and np.isfinite(q).all()
    expect = np.clip(tau, -5.0, 5.0) if name == "pinocchio, limits" else tau
    np.testing.assert_array_equal(plant.last_applied_torque, expect)
    plant.reset()
    assert plant.last_applied_torque is None


def test_a_transparent_wrapper_is_the_inner_plant(rpr):
    inner = PinocchioPlant(rpr, friction=0.3, torque_limits=5.0)
    wrapped = PlantWrapper(inner)
    assert wrapped.limiter is inner.limiter and wrapped.robot is inner.robot
    tau = np.array([8.0, -6.0, 1.0])
    a = wrapped.advance(0.0, Q0, np.ones(3), tau, 1e-3)
    b = PinocchioPlant(rpr, friction=0.3, torque_limits=5.0).advance(0.0, Q0, np.ones(3), tau, 1e-3)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(wrapped.last_applied_torque, inner.last_applied_torque)
    np.testing.assert_array_equal(wrapped.mass_matrix(Q0), inner.mass_matrix(Q0))
    with pytest.raises(ArgumentError, match="inner must be a rac.sim.Plant"):
        PlantWrapper("a plant")


def _controllers(rpr):
    ctrl, _, _ = build_adaptive(PaperConfig())
    task = PlanarPosition(rpr, "ee")
    ns = NiemeyerSlotineController(task, PaperConfig().circle(), RPRRegressor(), K_D=50.0, P=5.0, Lambda=10.0,
                                   lambda_s=5.0)
    inner, _, _ = build_adaptive(PaperConfig())
    return {"adaptive": ctrl, "niemeyer-slotine": ns, "limited": Limited(inner, effort=50.0),
            "wrapper": ControllerWrapper(build_adaptive(PaperConfig())[0]), "joint pd": JointPD(rpr, Q_GOAL),
            "minimal": Minimal(rpr)}


CONTROLLERS = ["adaptive", "niemeyer-slotine", "limited", "wrapper", "joint pd", "minimal"]


@pytest.mark.parametrize("name", CONTROLLERS)
def test_every_controller_declares_what_the_drivers_use(rpr, name):
    ctrl = _controllers(rpr)[name]
    n, p = ctrl.n, ctrl.p
    assert isinstance(ctrl, Controller) and ctrl.robot.nq == n == 3
    assert np.shape(ctrl.theta_hat0) == (p,) and np.shape(ctrl.theta_hat) == (p,)
    assert ctrl.last_output is None
    task_space = name not in ("joint pd", "minimal")
    assert (ctrl.regressor is not None) == task_space and (ctrl.task is not None) == task_space
    if name in ("limited", "wrapper"):
        assert ctrl.regressor is ctrl.inner.regressor and ctrl.task is ctrl.inner.task
    dyn = PinocchioPlant(ctrl.robot).rigid_body_dynamics()
    f = ctrl.closed_loop_rhs(dyn)
    assert f is None or callable(f)
    if name in ("niemeyer-slotine", "limited", "joint pd", "minimal"):
        assert f is None  # no fused right-hand side (Limited changes τ)
    out = ctrl.evaluate(0.1, Q0, np.zeros(n), ctrl.theta_hat)
    assert ctrl.desired_rotation(0.1, out) is None  # position tasks and joint space: no R_d
    assert (out.e is not None) == task_space
    tau = ctrl.step(0.1, Q0, np.zeros(n), 1e-3)
    assert tau.shape == (n,) and ctrl.last_output is not None
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.theta_hat, ctrl.theta_hat0)
    assert ctrl.last_output is None


def test_a_transparent_controller_wrapper_keeps_the_fused_rhs_and_a_changing_one_drops_it(rpr):
    def fused(t, y, ydot):  # a stand-in for a native call
        return 1

    class Fast(JointPD):
        def closed_loop_rhs(self, dynamics):
            return fused

    dyn = PinocchioPlant(rpr).rigid_body_dynamics()
    assert ControllerWrapper(Fast(rpr, Q_GOAL)).closed_loop_rhs(dyn) is fused
    assert Limited(Fast(rpr, Q_GOAL), effort=5.0).closed_loop_rhs(dyn) is None

    class Doubling(ControllerWrapper):
        def evaluate(self, t, q, qd, theta_hat):
            out = self.inner.evaluate(t, q, qd, theta_hat)
            return ControllerOutput(tau=2 * out.tau, theta_hat_dot=out.theta_hat_dot)

    doubled = Doubling(Fast(rpr, Q_GOAL))
    assert doubled.closed_loop_rhs(dyn) is None
    tau, _ = doubled.rates(0.0, Q0, np.zeros(3), np.zeros(0))  # from the wrapper's own evaluate
    np.testing.assert_allclose(tau, 2 * JointPD(rpr, Q_GOAL).evaluate(0.0, Q0, np.zeros(3), np.zeros(0)).tau)
    np.testing.assert_allclose(doubled.step(0.0, Q0, np.zeros(3), 1e-3), tau)


# -- the three tests -----------------------------------------------------------------------------------
def _rate_limited(rpr):
    return PinocchioPlant(rpr, torque_rate_limit=50.0)


def test_a_wrapper_of_a_rate_limited_plant_honours_the_limit_or_is_refused(rpr):
    """A rate limit is never silently ignored: PlantWrapper (and a wrapper that advances the inner plant)
    honour it in simulate_sampled; a wrapper that would integrate the inner acceleration, and a plant that
    declares a limit its advance cannot apply, are refused, saying so; simulate refuses them all."""
    ctrl = JointPD(rpr, Q_GOAL)
    kw = dict(duration=0.3, dt=1e-3)
    bare = simulate_sampled(ctrl, _rate_limited(rpr), Q0, **kw)
    applied = bare.signal("tau_applied")[:-1]
    assert np.abs(np.diff(applied, axis=0)).max() <= 0.05 + 1e-12  # 50 N m/s at 1 ms
    assert max(bare.limits["applied"]["fraction"]) > 0.5
    # PlantWrapper: the same run, with the applied torque and the limit figures
    wrapped = simulate_sampled(ctrl, PlantWrapper(_rate_limited(rpr)), Q0, **kw)
    np.testing.assert_array_equal(wrapped.q, bare.q)
    np.testing.assert_array_equal(wrapped.signal("tau_applied"), bare.signal("tau_applied"))
    assert wrapped.limits["applied"] == bare.limits["applied"]
    # a wrapper of the user's that advances the inner plant: the limit acts (the applied torque is unknown,
    # and the result says so)
    stepping = simulate_sampled(ctrl, SteppingWrapper(_rate_limited(rpr)), Q0, **kw)
    np.testing.assert_array_equal(stepping.q, bare.q)
    assert ("tau_applied" not in stepping.signals
            and "last_applied_torque" in stepping.info["not_recorded"]["tau_applied"])
    assert "tau_applied" not in bare.info["not_recorded"]  # (V: the PD controller has no regressor)
    # ... one that integrates the inner acceleration: refused, with what would be lost
    with pytest.raises(LimitError, match="torque-rate limit.*lose the limit"):
        simulate_sampled(ctrl, DelegatingPlant(_rate_limited(rpr)), Q0, **kw)
    with pytest.raises(LimitError, match="torque-rate limit.*would be lost"):
        simulate_sampled(ctrl, DeclaresRateLimit(PinocchioPlant(rpr)), Q0, **kw)
    with pytest.raises(LimitError, match="torque-rate limit.*would be lost"):
        simulate_sampled(ctrl, Disturbed(_rate_limited(rpr)), Q0, **kw)
    # the continuous simulate refuses every one of them, as it refuses the bare plant
    for plant in (_rate_limited(rpr), PlantWrapper(_rate_limited(rpr)), DelegatingPlant(_rate_limited(rpr)),
                  SteppingWrapper(_rate_limited(rpr)), DeclaresRateLimit(PinocchioPlant(rpr)),
                  Disturbed(_rate_limited(rpr))):
        with pytest.raises(LimitError, match="torque-rate limit"):
            simulate(ctrl, plant, Q0, duration=0.05)


def test_a_wrapper_keeps_V_and_the_fast_path(rpr):
    """Theorem 1's V and the plant's fast path survive a PlantWrapper and a Limited wrapper."""
    ctrl, plant, q0 = build_adaptive(PaperConfig(duration=0.2))
    ref = simulate(ctrl, plant, q0, duration=0.2)
    res = simulate(ctrl, PlantWrapper(plant), q0, duration=0.2)
    assert np.isfinite(res.V).all()
    np.testing.assert_array_equal(res.q, ref.q)
    np.testing.assert_array_equal(res.V, ref.V)
    assert "not_recorded" not in res.info
    limited = simulate(Limited(ctrl, effort=1e4), plant, q0, duration=0.2)
    assert np.isfinite(limited.V).all() and limited.theta_true is not None
    # a plant that does not know its parameters: no V, and the result says why
    blind = simulate(ctrl, DelegatingPlant(plant), q0, duration=0.05)
    assert "V" not in blind.signals and "true_parameters" in blind.info["not_recorded"]["V"]
    np.testing.assert_allclose(limited.q, ref.q, atol=1e-9)


@pytest.mark.parametrize("loop", ["continuous", "sampled"])
def test_a_joint_space_controller_without_task_fields_runs_through_both_simulators(rpr, loop, tmp_path):
    ctrl = JointPD(rpr, Q_GOAL)
    plant = PinocchioPlant(rpr, friction=0.2)
    if loop == "continuous":
        res = simulate(ctrl, plant, Q0, duration=1.5, output_period=1e-2)
    else:
        res = simulate_sampled(ctrl, plant, Q0, duration=1.5, dt=1e-3)
    N = len(res.t)
    assert res.x.shape == res.x_d.shape == res.e.shape == (N, 0)
    assert res.theta_hat.shape == (N, 0) and "V" not in res.signals and res.R_d is None
    assert res.signals["tau_p"].shape == (N, 3)
    assert np.linalg.norm(res.q[-1] - Q_GOAL) < 0.05 * np.linalg.norm(Q0 - Q_GOAL)  # the PD loop converges
    back = SimulationResult.load(res.save(tmp_path / "pd.npz"))
    assert back.e.shape == (N, 0) and back.x_d.shape == (N, 0)
    np.testing.assert_array_equal(back.q, res.q)
    from rac.viz.runfile import load_run

    assert load_run(tmp_path / "pd.npz").e.shape == (N, 0)
    from rac.experiments.arm import arm_metrics

    block = arm_metrics(res)  # the metrics tolerate a run without a task error (|e| = 0)
    assert block["e_max"] == 0.0 and "limits" in block


def test_a_controller_that_sets_only_the_documented_fields_steps(rpr):
    ctrl = Minimal(rpr)
    assert ctrl.last_output is None and ctrl.regressor is None and ctrl.task is None
    tau = ctrl.step(0.0, Q0, np.zeros(3), 1e-3)  # theta_hat is θ̂(0) until the first step
    np.testing.assert_allclose(tau, -Q0)
    np.testing.assert_allclose(ctrl.theta_hat, [1.0005, -0.99975])
    assert ctrl.last_output.tau is not None
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.theta_hat, [1.0, -1.0])
    fresh = Minimal(rpr)
    np.testing.assert_array_equal(fresh.theta_hat, fresh.theta_hat0)  # read before any step
    res = simulate_sampled(Minimal(rpr), PinocchioPlant(rpr), Q0, duration=0.1)
    np.testing.assert_allclose(res.theta_hat[-1], [1.0 + 0.05, -1.0 + 0.025])
    res = simulate(Minimal(rpr), PinocchioPlant(rpr), Q0, duration=0.1, output_period=1e-2)
    np.testing.assert_allclose(res.theta_hat[-1], [1.05, -0.975], atol=1e-9)

    class Empty(Controller):
        def __init__(self, robot):
            self.robot, self.n, self.p = robot, robot.nq, 0

        def evaluate(self, t, q, qd, theta_hat):
            return ControllerOutput(tau=np.zeros(3), theta_hat_dot=np.zeros(0))

    with pytest.raises(AttributeError, match="theta_hat0"):
        Empty(rpr).step(0.0, Q0, np.zeros(3), 1e-3)
    with pytest.raises(AttributeError, match="no attribute 'gains'"):
        Empty(rpr).gains


# -- the hooks the drivers call ----------------------------------------------------------------------------------
class FusedPD(JointPD):
    """A joint PD with a fused right-hand side written in Python from the plant's description."""

    def __init__(self, *a, refuse=False, **kw):
        super().__init__(*a, **kw)
        self.refuse, self.asked, self.calls = refuse, [], 0

    def closed_loop_rhs(self, dynamics):
        self.asked.append(dynamics)
        acc, n = dynamics.acceleration_function(), self.n

        def f(t, y, ydot):
            self.calls += 1
            if self.refuse:
                return 3
            q, qd = y[:n], y[n:2 * n]
            ydot[:n], ydot[n:] = qd, acc(t, q, qd, self.kp * (self.q_goal - q) - self.kd * qd)
            return 0

        return f


@pytest.mark.parametrize("refuse", [False, True])
def test_simulate_uses_the_fused_rhs_the_controller_offers(rpr, refuse):
    plant = PinocchioPlant(rpr, friction=0.2)
    ref = simulate(JointPD(rpr, Q_GOAL), plant, Q0, duration=0.5)
    assert ref.info["native_rhs"] is False
    ctrl = FusedPD(rpr, Q_GOAL, refuse=refuse)
    res = simulate(ctrl, plant, Q0, duration=0.5)
    assert len(ctrl.asked) == 1 and isinstance(ctrl.asked[0], RigidBodyDynamics)
    assert res.info["native_rhs"] is True and ctrl.calls > 0
    assert res.info["rhs_evaluations"] == ref.info["rhs_evaluations"]
    np.testing.assert_array_equal(res.q, ref.q)  # the same ẏ, refused calls by the Python path
    # a plant without a plain description (a limiter): the hook is not asked
    ctrl = FusedPD(rpr, Q_GOAL)
    res = simulate(ctrl, PinocchioPlant(rpr, torque_limits=True), Q0, duration=0.1)
    assert ctrl.asked == [] and res.info["native_rhs"] is False


def test_the_desired_rotation_is_asked_once_and_recorded_while_given(rpr):
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])

    class Asked(JointPD):
        def __init__(self, *a, rotation=None):
            super().__init__(*a)
            self.rotation, self.asked = rotation, 0

        def desired_rotation(self, t, output):
            self.asked += 1
            return self.rotation

    none = Asked(rpr, Q_GOAL)
    res = simulate_sampled(none, PinocchioPlant(rpr), Q0, duration=0.05)
    assert none.asked == 1 and res.R_d is None
    turning = Asked(rpr, Q_GOAL, rotation=R)
    res = simulate(turning, PinocchioPlant(rpr), Q0, duration=0.05, output_period=1e-2)
    assert turning.asked == len(res.t) and res.R_d.shape == (len(res.t), 3, 3)
    np.testing.assert_array_equal(res.R_d[-1], R)
    assert Limited(turning, effort=5.0).desired_rotation(0.0, None) is R  # a wrapper delegates it


# -- names, reports --------------------------------------------------------------------------------------------
def test_dt_is_the_control_period_and_period_its_deprecated_name(rpr):
    ctrl, plant = JointPD(rpr, Q_GOAL), PinocchioPlant(rpr)
    res = simulate_sampled(ctrl, plant, Q0, duration=0.02, dt=2e-3)
    assert res.info["dt"] == res.info["period"] == 2e-3 and len(res.t) == 11
    with pytest.warns(DeprecationWarning, match="period=.*deprecated.*dt"):
        old = simulate_sampled(ctrl, plant, Q0, duration=0.02, period=2e-3)
    np.testing.assert_array_equal(old.q, res.q)
    with pytest.raises(ArgumentError, match="dt only"):
        simulate_sampled(ctrl, plant, Q0, duration=0.02, dt=1e-3, period=1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        assert simulate_sampled(ctrl, plant, Q0, duration=0.02).info["dt"] == 1e-3  # the default, 1 kHz


def test_one_limit_report_with_the_old_excursion_figures(rpr):
    """The recorded report has the per-joint figures and the coarse ones (samples, joints by name,
    max_ratio) that the deprecated limit_excursions gave; its old layout is excursions_view."""
    ctrl = JointPD(rpr, Q0 + np.array([0.0, -0.5, 0.0]), kp=400.0)  # r1 driven below its lower limit 0
    plant = PinocchioPlant(rpr)
    res = simulate_sampled(ctrl, plant, Q0, duration=0.5)
    lim = res.limits
    below = res.q[:, 1] < 0.0
    assert below.any() and lim["position"]["samples"] == int(below.sum())
    assert lim["position"]["joints"] == {"r1": int(below.sum())}
    assert 0 < lim["effort"]["max_ratio"] < 1 and lim["velocity"]["max_ratio"] > 0
    with pytest.warns(DeprecationWarning, match="limit_excursions"):
        old = limit_excursions(res, plant)
    assert old == excursions_view(lim)
    assert set(old) == {"effort", "velocity", "position"} and set(old["effort"]) == {"samples", "joints", "max_ratio"}


def test_the_drivers_probe_no_private_or_declared_attribute():
    """``rac/sim`` reads what the contracts declare as attributes, never by getattr/hasattr probing."""
    declared = {"n", "joint_names", "robot", "substeps", "limiter", "last_applied_torque", "torque_rate_limit",
                "reset", "advance", "acceleration", "mass_matrix", "true_parameters", "rigid_body_dynamics",
                "lower_limits", "upper_limits", "velocity_limits", "effort_limits", "theta_hat", "theta_hat0",
                "last_output", "regressor", "task", "evaluate", "rates", "output", "step", "lyapunov",
                "closed_loop_rhs", "desired_rotation", "trajectory", "inner"}
    probe = re.compile(r"\b(?:getattr|hasattr)\(\s*[^,()]+(?:\([^()]*\))?\s*,\s*['\"](\w+)['\"]")
    for path in sorted((ROOT / "rac" / "sim").glob("*.py")):
        names = probe.findall(path.read_text())
        bad = [n for n in names if n.startswith("_") or n in declared]
        assert not bad, f"{path.name} probes {bad}"
