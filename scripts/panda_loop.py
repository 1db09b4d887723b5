#!/usr/bin/env python
"""A 1 kHz torque loop on Panda, the way you would run rac on a real arm.

The "robot" here is rac's Plant (Pinocchio ABA, a 0.5 kg heavier hand than the
controller's model, some joint friction); replace `read_state` / `send_torque`
with your robot's interface. The controller tracks a horizontal circle with the
hand while the null-space term keeps the joints near their start.

    python scripts/panda_loop.py            # prints tracking error and step timing
"""

from __future__ import annotations

import time

import numpy as np

import rac


def run(duration: float = 4.0, dt: float = 1e-3, verbose: bool = True) -> dict:
    robot = rac.load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    task = rac.Position(robot, "panda_hand_tcp")
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    traj = rac.Circle(center=tuple(task.value(q) - [0.1, 0.0, 0.0]), radius=0.1, period=4.0)
    regressor = rac.PinocchioRegressor(robot)
    theta_nominal = regressor.parameters_of(robot)  # the URDF's values as the initial guess

    # A sampled loop is stable only if dt * eig(M^-1 K_r) stays well below 1: the wrist's
    # inertia is ~0.006 kg m^2, so shape the velocity gain by the inertia (100 1/s). With a
    # diagonal K_r = 100 diag(M) instead, this loop diverges at 1 kHz once adaptation is on
    # (it runs at 2 kHz).
    M0 = robot.mass_matrix(q)
    K_r = 100.0 * M0
    Gamma_inv = 0.02
    # The adaptation gain grows like w_t^2: cap w_t for the sample period (rac.controllers.weighting).
    probe = rac.AdaptiveController(task, traj, regressor, K_r=K_r, Gamma_inv=Gamma_inv, gamma=10.0, lam=-1.0)
    Y = probe.evaluate(0.0, q, np.full(robot.nq, 0.5), theta_nominal).Y
    w_max = rac.safe_w_max(dt, Y, probe.Gamma_inv, M0)
    ctrl = rac.AdaptiveController(task, traj, regressor, K_r=K_r, Gamma_inv=Gamma_inv, gamma=10.0, lam=-1.0,
                                  objective=rac.Quadratic(q, 1.0), theta_hat0=theta_nominal,
                                  weighting=rac.Saturated(rac.PaperWeighting(), w_max=w_max))

    arm = rac.PinocchioPlant(robot, payload_mass=0.5, payload_frame="panda_hand_tcp", friction=0.1)
    qd = np.zeros(robot.nq)
    errors, step_time = [], 0.0
    for k in range(int(round(duration / dt))):
        t = k * dt
        t0 = time.perf_counter()
        tau = ctrl.step(t, q, qd, dt)  # <- the controller: measured state in, torque out
        step_time += time.perf_counter() - t0
        # the "robot": hold tau for dt (semi-implicit Euler on 10 sub-steps)
        for _ in range(10):
            qd = qd + dt / 10 * arm.acceleration(t, q, qd, tau)
            q = q + dt / 10 * qd
        errors.append(np.linalg.norm(task.value(q) - traj.sample(t + dt)[0]))
    errors = np.array(errors)
    last = errors[-int(round(1.0 / dt)):]
    out = {"e_max": errors.max(), "e_max_last_1s": last.max(), "step_us": step_time / len(errors) * 1e6,
           "w_max": w_max}
    if verbose:
        print(f"w_max = {w_max:.3g}; max |e| {out['e_max'] * 1e3:.2f} mm, "
              f"over the last second {out['e_max_last_1s'] * 1e3:.3f} mm; "
              f"controller step {out['step_us']:.1f} us")
    return out


if __name__ == "__main__":
    run()
