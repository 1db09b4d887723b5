"""Contracts of the Controller and Plant interfaces, and that the drivers use nothing else.

* Every controller: ``evaluate`` changes no state; ``step`` returns evaluate's τ and
  advances θ̂ by exactly one Euler step dt θ̂̇; ``last_output`` is that evaluation.
* A computed-torque controller written here in ~30 lines runs through ``simulate`` and
  ``simulate_sampled`` unchanged, and so does a plant written here.
* The simulators record what the controller returned (one evaluation per sample).
"""

from __future__ import annotations

import numpy as np
import pytest

from rac.controllers import AdaptiveController, Controller, ControllerOutput, NiemeyerSlotineController
from rac.controllers.weighting import Constant
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.robot.rpr import THETA_PAPER, RPRRegressor
from rac.sim import PinocchioPlant, Plant, simulate, simulate_sampled
from rac.task.objectives import Quadratic
from rac.task.redundancy import pseudo_inverse
from rac.task.tasks import PlanarPosition
from rac.task.trajectories import Circle


class ComputedTorque(Controller):
    """τ = M(q) (J⁺(ẍ_d - J̇q̇ - K_d ė - K_p e) + P_J(-k q̇)) + C q̇ + g, no adaptation (p = 0)."""

    def __init__(self, task, trajectory, kp=100.0, kd=20.0, k_null=5.0):
        self.task, self.trajectory, self.robot = task, trajectory, task.robot
        self.n, self.p = self.robot.nq, 0
        self.theta_hat0 = self.theta_hat = np.zeros(0)
        self.kp, self.kd, self.k_null = kp, kd, k_null

    def evaluate(self, t, q, qd, theta_hat):
        x_d, xd_d, xdd_d = self.trajectory.sample(t)
        st = self.task.evaluate(q, qd)
        e, ed = st.x - x_d, st.xdot - xd_d
        Jp, _ = pseudo_inverse(st.J)
        null = -self.k_null * qd
        qdd = Jp @ (xdd_d - st.Jdot @ qd - self.kd * ed - self.kp * e) + null - Jp @ (st.J @ null)
        r = self.robot
        tau = r.mass_matrix(q) @ qdd + r.coriolis_matrix(q, qd) @ qd + r.gravity(q)
        return ControllerOutput(tau=tau, theta_hat_dot=np.zeros(0), x=st.x, x_d=np.asarray(x_d), e=e,
                                signals={"qdd_ref": qdd})


class SemiImplicitEulerPlant(Plant):
    """A test plant that steps itself (semi-implicit Euler on M q̈ = τ - C q̇ - g) in sampled loops."""

    def __init__(self, robot, substeps=20):
        self.robot, self.n, self.joint_names, self.substeps = robot, robot.nq, robot.joint_names, substeps
        self.advanced = 0

    def acceleration(self, t, q, qd, tau):
        raise NotImplementedError("this plant only steps itself")

    def mass_matrix(self, q):
        return self.robot.mass_matrix(q)

    def advance(self, t, q, qd, tau, dt):
        h = dt / self.substeps
        r = self.robot
        for _ in range(self.substeps):
            qdd = np.linalg.solve(r.mass_matrix(q), tau - r.coriolis_matrix(q, qd) @ qd - r.gravity(q))
            qd = qd + h * qdd
            q = q + h * qd
        self.advanced += 1
        return q, qd


@pytest.fixture
def computed_torque(rpr):
    return ComputedTorque(PlanarPosition(rpr, "ee"), PaperConfig().circle())


def _controllers(rpr, panda):
    ctrl_paper, _, q_paper = build_adaptive(PaperConfig())
    task = PlanarPosition(rpr, "ee")
    ct = ComputedTorque(task, PaperConfig().circle())
    ns = NiemeyerSlotineController(task, PaperConfig().circle(), RPRRegressor(), K_D=50.0, P=5.0, Lambda=10.0,
                                   lambda_s=5.0)
    return [("adaptive", ctrl_paper, q_paper), ("computed torque", ct, q_paper), ("niemeyer-slotine", ns, q_paper)]


@pytest.mark.parametrize("which", ["adaptive", "computed torque", "niemeyer-slotine"])
def test_step_is_an_euler_step_of_evaluate(which, rpr, panda, rng):
    name, ctrl, q0 = [c for c in _controllers(rpr, panda) if c[0] == which][0]
    for k in range(3):
        q = q0 + 0.05 * rng.standard_normal(ctrl.n)
        qd = rng.standard_normal(ctrl.n)
        t, dt = 0.3 + k, 1e-3
        th_before = ctrl.theta_hat.copy()
        out = ctrl.evaluate(t, q, qd, th_before)
        np.testing.assert_array_equal(ctrl.theta_hat, th_before)  # evaluate changes no state
        tau = ctrl.step(t, q, qd, dt)
        # 1e-12 relative: step may run natively (rac/_native), evaluate is the Python reference
        np.testing.assert_allclose(tau, out.tau, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ctrl.theta_hat, th_before + dt * out.theta_hat_dot, rtol=1e-12, atol=1e-12)
        assert ctrl.last_output is not None
        np.testing.assert_allclose(ctrl.last_output.tau, tau, atol=0)
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.theta_hat, ctrl.theta_hat0)
    assert ctrl.last_output is None


def test_computed_torque_runs_through_both_simulators(computed_torque, rpr):
    q0 = PaperConfig().q0_paper
    from rac.robot.rpr import from_paper
    q0 = from_paper(np.asarray(q0))
    res = simulate(computed_torque, PinocchioPlant(rpr), q0, duration=1.0)
    en = np.linalg.norm(res.e, axis=1)
    assert en[-1] < 1e-5 and en[0] > 1e-3  # starts 3.3 mm off, converges
    assert res.theta_hat.shape == (len(res.t), 0)
    assert "V" not in res.signals and res.signals["qdd_ref"].shape == (len(res.t), 3)
    sampled = simulate_sampled(computed_torque, PinocchioPlant(rpr), q0, duration=1.0, dt=1e-3)
    assert np.linalg.norm(sampled.e[-1]) < 1e-4
    np.testing.assert_allclose(sampled.q[-1], res.q[-1], atol=1e-3)


def test_a_plant_written_here_runs_through_simulate_sampled(rpr):
    ctrl, aba, q0 = build_adaptive(PaperConfig(), adapt=False, theta_hat0=THETA_PAPER)
    plant = SemiImplicitEulerPlant(rpr)
    res = simulate_sampled(ctrl, plant, q0, duration=0.5, dt=1e-3)
    assert plant.advanced == len(res.t) - 1
    # same loop on the ABA plant (RK4 inside each period): the two integrations agree
    ref = simulate_sampled(ctrl, aba, q0, duration=0.5, dt=1e-3)
    assert np.abs(res.q - ref.q).max() < 5e-4
    assert np.linalg.norm(res.e[-1]) < 0.6 * np.linalg.norm(res.e[0])
    # the ODE driver needs the plant's forward dynamics and says so
    with pytest.raises(NotImplementedError, match="steps itself"):
        simulate(ctrl, plant, q0, duration=0.1)


def test_simulators_record_what_the_controller_returned(rpr):
    """Each recorded sample is one evaluation at the recorded state, not a later re-evaluation."""
    ctrl, plant, q0 = build_adaptive(PaperConfig(duration=0.3))
    seen = []
    res = simulate(ctrl, plant, q0, duration=0.3, on_sample=lambda t, s: seen.append((t, s.output.tau.copy())))
    assert len(seen) == len(res.t) and [t for t, _ in seen] == list(res.t)
    np.testing.assert_array_equal(np.array([tau for _, tau in seen]), res.tau)
    for i in (0, 100, 300):
        out = ctrl.evaluate(res.t[i], res.q[i], res.qd[i], res.theta_hat[i])
        np.testing.assert_allclose(res.tau[i], out.tau, atol=1e-9)
        np.testing.assert_allclose(res.signals["v"][i], out.signals["v"], atol=1e-12)
    # the sampled loop records step()'s own output and the estimate used for it
    seen.clear()
    res = simulate_sampled(ctrl, plant, q0, duration=0.05, dt=1e-3, on_sample=lambda t, s: seen.append(s))
    assert len(seen) == len(res.t)
    for s in seen[:-1]:
        out = ctrl.evaluate(s.t, s.q, s.qd, s.theta_hat)
        np.testing.assert_allclose(s.output.tau, out.tau, atol=1e-12)


def test_V_is_monitored_where_the_controller_provides_it(rpr):
    ctrl, plant, q0 = build_adaptive(PaperConfig(duration=0.5))
    res = simulate(ctrl, plant, q0, duration=0.5)
    assert np.isfinite(res.V).all() and res.info["lyapunov_increase_max"] <= 1e-7 * res.V[0]
    # a controller whose parameterisation the plant does not know: no V, no error
    ctrl2 = AdaptiveController(PlanarPosition(rpr, "ee"), Circle.through((0.83, 0.19), 0.2, 5.0), RPRRegressor(),
                               K_r=50.0, Gamma_inv=5.0, gamma=10.0, lam=-1.0, objective=Quadratic(q0, 1.0))
    res2 = simulate(ctrl2, plant, q0, duration=0.1, theta_true=np.zeros(4))  # wrong size: ignored
    assert "V" not in res2.signals


@pytest.mark.parametrize("law", ["composite", "concurrent"])
def test_every_update_law_runs_through_both_simulators(law):
    """A law with filter states (rac.controllers.update_laws): its states are integrated with the arm in
    simulate (θ̂ recorded with them, width p = n_params + n_states), each recorded sample is the
    controller's evaluation there, the law's diagnostics are signals; in simulate_sampled the step's τ
    is evaluate's at (θ̂_k, z_k) (z_k advanced over the period, recorded with the next sample)."""
    ctrl, plant, q0 = build_adaptive(PaperConfig(duration=0.2), law=law)
    assert ctrl.p == ctrl.n_params + ctrl.law.n_states and ctrl.law.n_states == 3 * 5 + 3
    res = simulate(ctrl, plant, q0, duration=0.2)
    assert res.theta_hat.shape == (len(res.t), ctrl.p)
    for name in ctrl.law.signal_names:
        assert np.isfinite(res.signals[name]).all()
    assert "V" in res.signals and "not_recorded" not in res.info  # Theorem 1's V on θ̂ (the states are not in it)
    assert res.theta_true.shape == (ctrl.n_params,)
    for i in (0, 100, 200):
        out = ctrl.evaluate(res.t[i], res.q[i], res.qd[i], res.theta_hat[i])
        np.testing.assert_allclose(res.tau[i], out.tau, atol=1e-9)
    ctrl2, plant2, _ = build_adaptive(PaperConfig(duration=0.05), law=law, weighting=Constant())
    seen = []
    res = simulate_sampled(ctrl2, plant2, q0, duration=0.05, dt=1e-3, on_sample=lambda t, s: seen.append(s))
    n_p = ctrl2.n_params
    for s, nxt in zip(seen[:-2], seen[1:-1]):
        th = np.concatenate((s.theta_hat[:n_p], nxt.theta_hat[n_p:]))
        np.testing.assert_allclose(s.output.tau, ctrl2.evaluate(s.t, s.q, s.qd, th).tau, atol=1e-12)


_LATER_BAD = {  # what a controller's evaluate returns from its 3rd call on, and the field the error names
    "tau_list": ("tau", lambda n, p: ([0.0] * n, np.zeros(p)), r"a list of length 3"),
    "tau_short": ("tau", lambda n, p: (np.zeros(1), np.zeros(p)), r"an array of shape \(1,\) and dtype float64"),
    "tau_int": ("tau", lambda n, p: (np.zeros(n, dtype=int), np.zeros(p)), r"an array of shape \(3,\) and dtype int64"),
    "theta_hat_dot_short": ("theta_hat_dot", lambda n, p: (np.zeros(n), np.ones(1)), r"an array of shape \(1,\)"),
}


@pytest.mark.parametrize("bad", sorted(_LATER_BAD))
@pytest.mark.parametrize("where", ["evaluate", "simulate_sampled"])
def test_a_bad_output_at_a_later_call_is_named(rpr, bad, where):
    """The output contract holds at every call, not only the first: a τ or θ̂̇ of the wrong type, length or
    dtype at the 3rd call is a ShapeError naming the field and the expected shape, never broadcast into
    θ̂ + dt θ̂̇ or a recorded row (a (1,) θ̂̇ would broadcast over p = 2 parameters: silent garbage)."""
    from rac.errors import ShapeError

    field, make, got = _LATER_BAD[bad]

    class Turns(Controller):
        def __init__(self, robot):
            super().__init__(robot, 2)
            self.calls = 0

        def evaluate(self, t, q, qd, theta_hat):
            self.calls += 1
            tau, thd = (np.zeros(self.n), np.zeros(self.p)) if self.calls < 3 else make(self.n, self.p)
            return ControllerOutput(tau=tau, theta_hat_dot=thd)

    ctrl, z = Turns(rpr), np.zeros(3)
    shape = r"\(3,\)" if field == "tau" else r"\(2,\)"
    with pytest.raises(ShapeError, match=rf"Turns\.evaluate returned {field} as {got}.*shape {shape}"):
        if where == "evaluate":
            for _ in range(3):
                ctrl.evaluate(0.0, z, z, np.zeros(2))
        else:
            simulate_sampled(ctrl, _Still(3), z, duration=0.01)


class _Still(Plant):
    """A plant that does not move."""

    def __init__(self, n):
        self.n = n

    def acceleration(self, t, q, qd, tau):
        return np.zeros(self.n)

    def mass_matrix(self, q):
        return np.eye(self.n)

    def advance(self, t, q, qd, tau, dt):
        return q, qd


def test_a_bad_first_output_is_named(rpr):
    from rac.errors import ShapeError

    class Short(Controller):  # wrong from the first output: the whole contract names it
        def evaluate(self, t, q, qd, theta_hat):
            return ControllerOutput(tau=np.zeros(2), theta_hat_dot=np.zeros(0))

    z = np.zeros(3)
    with pytest.raises(ShapeError, match=r"Short\.evaluate returned tau as an array of shape \(2,\)"):
        Short(rpr).evaluate(0.0, z, z, np.zeros(0))
