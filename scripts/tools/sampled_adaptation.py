#!/usr/bin/env python
"""The sampled adaptation update compared at 1 kHz: explicit (with and without today's cap on
w_t) versus implicit (no cap), on the paper's RPR run and on Panda with an unknown payload.

    python scripts/tools/sampled_adaptation.py    # prints docs/sampled-loops.md's table (about a minute)

Each row is one ``rac.simulate_sampled`` run; tests/test_adaptation.py pins the figures.
"""

from __future__ import annotations

import numpy as np

import rac
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.robot.registry import KNOWN_ROBOTS

PERIOD = 1e-3
PANDA_Q0 = np.array(KNOWN_ROBOTS["panda"].q0)


def _summary(run, window: float) -> dict:
    """Run ``run()`` -> SimulationResult; max and RMS |e| over the last ``window`` s, max |τ|."""
    try:
        res, diverged = run(), None
    except rac.SimulationDivergedError as err:
        res, diverged = err.partial, err.t
    en = np.linalg.norm(res.e, axis=1)
    late = res.t >= res.t[-1] - window if diverged is None else np.zeros(len(res.t), bool)
    return {"diverged_at": diverged,
            "e_max_late": float(en[late].max()) if late.any() else None,
            "e_rms_late": float(np.sqrt(np.mean(en[late] ** 2))) if late.any() else None,
            "tau_max": float(np.abs(res.tau).max()),
            "theta_hat_norm_max": float(np.linalg.norm(res.theta_hat, axis=1).max()),
            "result": res}


def rpr_cases(duration: float = 10.0) -> dict:
    """The paper's run (section 6.6, θ̂(0) = 0) sampled at 1 kHz, last 5 s."""
    cfg = PaperConfig(duration=duration)
    ctrl, plant, q0 = build_adaptive(cfg)
    probe = ctrl.evaluate(0.3, q0, np.array([1.0, 2.0, -3.0]), np.zeros(5))
    w_max = rac.safe_w_max(PERIOD, probe.Y, ctrl.Gamma_inv, plant.mass_matrix(q0))
    out = {"w_max": w_max}
    for name, weighting, update in (("explicit", None, "explicit"),
                                    ("explicit, capped", rac.Saturated(rac.PaperWeighting(), w_max), "explicit"),
                                    ("implicit", None, "implicit")):
        ctrl, plant, q0 = build_adaptive(cfg, weighting=weighting)
        ctrl.update = update
        plant.substeps = 4
        out[name] = _summary(lambda: rac.simulate_sampled(ctrl, plant, q0, duration=duration, dt=PERIOD), 5.0)
    return out


def _panda_setup():
    robot = rac.load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    task = rac.Position(robot, "panda_hand_tcp")
    traj = rac.Circle(center=tuple(task.value(PANDA_Q0) - [0.1, 0.0, 0.0]), radius=0.1, period=4.0)
    reg = rac.PinocchioRegressor(robot)
    M0 = robot.mass_matrix(PANDA_Q0)

    def controller(theta0, weighting=None, **kw):
        return rac.AdaptiveController(task, traj, reg, K_r=100 * M0, Gamma_inv=0.02, gamma=10.0, lam=-1.0,
                                      objective=rac.Quadratic(PANDA_Q0, 1.0), theta_hat0=theta0,
                                      weighting=weighting or rac.PaperWeighting(), **kw)

    def plant(payload):
        return rac.PinocchioPlant(robot, payload_mass=payload, payload_frame="panda_hand_tcp", friction=0.1,
                                  substeps=4)

    return robot, task, traj, reg, M0, controller, plant


def panda_cases(duration: float = 10.0, payload: float = 1.0) -> dict:
    """Panda, position task, circle r = 0.1 m in 4 s, K_r = 100 M(q0), Γ⁻¹ = 0.02, the paper's
    w_t; the plant carries ``payload`` kg at the hand the model lacks and friction 0.1 N m s.
    From the URDF's θ̂(0) ("nominal") and from θ̂(0) = 0; last 5 s."""
    robot, task, traj, reg, M0, controller, make_plant = _panda_setup()
    q0 = PANDA_Q0
    nominal = reg.parameters_of(robot)
    probe = controller(nominal)
    Y = probe.evaluate(0.0, q0, np.full(robot.nq, 0.5), nominal).Y
    w_max = rac.safe_w_max(PERIOD, Y, probe.Gamma_inv, M0)
    out = {"w_max": w_max}
    for start, theta0 in (("nominal", nominal), ("zero", np.zeros_like(nominal))):
        for name, kw in (("non-adaptive", dict(adapt=False)),
                         ("explicit", {}),
                         ("explicit, capped", dict(weighting=rac.Saturated(rac.PaperWeighting(), w_max))),
                         ("implicit", dict(update="implicit"))):
            ctrl = controller(theta0, **kw)
            plant = make_plant(payload)
            out[f"{start}, {name}"] = _summary(
                lambda: rac.simulate_sampled(ctrl, plant, q0, duration=duration, dt=PERIOD), 5.0)
    return out


def noisy_panda_cases(noise_qd: float, duration: float = 10.0, seed: int = 0) -> dict:
    """The Panda run from the URDF's θ̂(0) with white measurement noise: q̇ with standard
    deviation ``noise_qd`` (rad/s) and q with noise_qd / 100 (rad), every sample. The tracking
    error is the true one. Cases: today's cap, the implicit update, and the implicit update
    with the σ-modification of eq. (23) (θ̄ = 1.2 ‖θ̂(0)‖, σ0 = 1e4, ramp 0.1)."""
    robot, task, traj, reg, M0, controller, make_plant = _panda_setup()
    nominal = reg.parameters_of(robot)
    probe = controller(nominal)
    Y = probe.evaluate(0.0, PANDA_Q0, np.full(robot.nq, 0.5), nominal).Y
    w_max = rac.safe_w_max(PERIOD, Y, probe.Gamma_inv, M0)
    cases = {"explicit, capped": dict(weighting=rac.Saturated(rac.PaperWeighting(), w_max)),
             "implicit": dict(update="implicit"),
             "implicit, sigma": dict(update="implicit", theta_bar=1.2 * np.linalg.norm(nominal), sigma0=1e4,
                                     sigma_width=0.1)}
    out = {}
    n_steps = int(round(duration / PERIOD))
    for name, kw in cases.items():
        rng = np.random.default_rng(seed)
        ctrl, plant = controller(nominal, **kw), make_plant(1.0)
        q, qd = PANDA_Q0.copy(), np.zeros(robot.nq)
        err = np.full(n_steps, np.nan)
        diverged = None
        for k in range(n_steps):
            t = k * PERIOD
            try:
                tau = ctrl.step(t, q + 0.01 * noise_qd * rng.standard_normal(robot.nq),
                                qd + noise_qd * rng.standard_normal(robot.nq), PERIOD)
            except (ValueError, ArithmeticError):
                diverged = t
                break
            q, qd = plant.advance(t, q, qd, tau, PERIOD)
            if not (np.isfinite(q).all() and np.abs(qd).max() < 1e3):
                diverged = t
                break
            err[k] = np.linalg.norm(task.value(q) - traj.sample(t + PERIOD)[0])
        late = err[n_steps // 2:]
        out[name] = {"diverged_at": diverged,
                     "e_rms_late": None if diverged is not None else float(np.sqrt(np.mean(late**2))),
                     "e_max_late": None if diverged is not None else float(late.max())}
    return out


def _fmt(row: dict) -> str:
    if row["diverged_at"] is not None:
        return f"diverges at t = {row['diverged_at']:.2f} s"
    return f"RMS {row['e_rms_late'] * 1e3:.3g} mm, max {row['e_max_late'] * 1e3:.3g} mm"


def main() -> None:
    rpr = rpr_cases()
    print(f"RPR, paper's run at 1 kHz (safe_w_max = {rpr['w_max']:.3g}); |e| over 5-10 s")
    for k, v in rpr.items():
        if k != "w_max":
            print(f"  {k:28s} {_fmt(v)}   max|tau| {v['tau_max']:.0f}")
    panda = panda_cases()
    print(f"Panda, 1 kg unknown payload, 1 kHz (safe_w_max = {panda['w_max']:.3g}); |e| over 5-10 s")
    for k, v in panda.items():
        if k != "w_max":
            print(f"  {k:28s} {_fmt(v)}   max|tau| {v['tau_max']:.0f}")
    for noise in (1e-3, 1e-2):
        print(f"Panda, θ̂(0) = URDF, q̇ noise {noise:g} rad/s, q noise {noise / 100:g} rad; |e| over 5-10 s")
        for k, v in noisy_panda_cases(noise).items():
            print(f"  {k:28s} {_fmt(v)}")


if __name__ == "__main__":
    main()
