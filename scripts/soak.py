#!/usr/bin/env python
"""Soak test: the adaptive law in a 1 kHz loop for an hour of simulated time.

Panda (fingers locked) tracks a 0.1 m circle (period 4 s) on the Pinocchio plant with a 0.5 kg
heavier hand; the controller uses the paper's w_t (section 6.6, unbounded: w_t ≈ 4e5 after an
hour), the implicit update of :mod:`rac.controllers.adaptation` and eq. (23)'s σ-modification
(θ̄ = 1.5 ‖θ_URDF‖, σ0 = 1, a lead-in of width 0.1), with the native step where it is built.
Nothing is stored per step: once per simulated minute the script records the process's
resident memory (RSS), the controller's step time (median and mean over the minute's steps,
``ctrl.step`` only), ‖θ̂‖ and the tracking error.

Pass criteria (exit status 1 if one fails):

* memory flat: RSS growth after the first minute (warm-up) ≤ 10 MB;
* θ̂ bounded: finite, and max ‖θ̂‖ ≤ 1.1 θ̄ (σ keeps it near the sphere ‖θ̂‖ = θ̄);
* no slowdown: the last minute's median step time within 10 % of the first's (``--no-timing``
  skips this one, as the CI version does: timings on a shared machine are not a test).

    python scripts/soak.py                     # one hour (3.6 M steps), prints a line a minute
    python scripts/soak.py --duration 120      # the 2-minute version (tests/test_soak.py)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

import rac

RSS_GROWTH_MB = 10.0  # allowed RSS growth after warm-up
THETA_MARGIN = 1.1  # max ‖θ̂‖ allowed, in units of θ̄
SLOWDOWN = 0.10  # allowed relative change of the median step time, last minute vs first


def rss_mb() -> float:
    """This process's resident set size, MB (Linux /proc; else the peak from getrusage)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def build(dt: float, backend: str = "auto"):
    """The controller, plant and start state of the soak (see the module docstring)."""
    robot = rac.load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    task = rac.Position(robot, "panda_hand_tcp")
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    traj = rac.Circle(center=tuple(task.value(q0) - [0.1, 0.0, 0.0]), radius=0.1, period=4.0)
    Y = rac.PinocchioRegressor(robot)
    theta_urdf = Y.parameters_of(robot)
    theta_bar = 1.5 * float(np.linalg.norm(theta_urdf))
    ctrl = rac.AdaptiveController(task, traj, Y, K_r=100 * robot.mass_matrix(q0), Gamma_inv=0.02, gamma=10.0,
                                  lam=-1.0, objective=rac.Quadratic(q0, 1.0), theta_hat0=0.8 * theta_urdf,
                                  weighting=rac.PaperWeighting(), update="implicit",
                                  theta_bar=theta_bar, sigma0=1.0, sigma_width=0.1, backend=backend)
    plant = rac.PinocchioPlant(robot, payload_mass=0.5, payload_frame="panda_hand_tcp", substeps=1)
    return ctrl, plant, task, traj, q0, theta_bar


def run(duration: float = 3600.0, rate: float = 1000.0, window: float = 60.0, backend: str = "auto",
        check_timing: bool = True, verbose: bool = True) -> dict:
    """Run the soak for ``duration`` s of simulated time at ``rate`` Hz; one record per ``window`` s.

    Returns a dict: ``windows`` (t_end s, rss_mb, step_us_median, step_us_mean, theta_norm_max,
    e_max m per window), ``rss_growth_mb`` (last window's RSS minus the first's), ``theta_norm_max``,
    ``theta_bar``, ``slowdown`` (last window's median step time / first's − 1), ``backend``,
    ``checks`` (name -> bool) and ``passed``.
    """
    dt = 1.0 / rate
    ctrl, plant, task, traj, q, theta_bar = build(dt, backend)
    qd = np.zeros_like(q)
    n_steps = int(round(duration * rate))
    per_window = int(round(window * rate))
    if n_steps < 2 * per_window:
        raise SystemExit(f"soak: duration {duration} s must cover at least two windows of {window} s")
    step_times = np.empty(per_window)
    windows = []
    th_max = e_max = 0.0
    perf = time.perf_counter
    wall0 = perf()
    for k in range(n_steps):
        t = k * dt
        t0 = perf()
        tau = ctrl.step(t, q, qd, dt)
        step_times[k % per_window] = perf() - t0
        q, qd = plant.advance(t, q, qd, tau, dt)
        if k % 10 == 0:  # ‖θ̂‖ and |e| every 10 ms: enough to bound them, cheap
            th_max = max(th_max, float(np.linalg.norm(ctrl.theta_hat)))
            e_max = max(e_max, float(np.linalg.norm(task.value(q) - traj.sample(t + dt)[0])))
        if (k + 1) % per_window == 0:
            rec = {"t_end": (k + 1) * dt, "rss_mb": rss_mb(), "step_us_median": float(np.median(step_times)) * 1e6,
                   "step_us_mean": float(step_times.mean()) * 1e6, "theta_norm_max": th_max, "e_max": e_max,
                   "wall_s": perf() - wall0}
            windows.append(rec)
            if verbose:
                print(f"t = {rec['t_end']:7.0f} s  RSS {rec['rss_mb']:7.1f} MB  "
                      f"step median {rec['step_us_median']:6.2f} us mean {rec['step_us_mean']:6.2f} us  "
                      f"max|θ̂| {th_max:8.3f} (θ̄ {theta_bar:.3f})  "
                      f"max|e| {e_max * 1e3:8.4f} mm  wall {rec['wall_s']:6.0f} s", flush=True)
            th_max = e_max = 0.0
    first, last = windows[0], windows[-1]
    out = {
        "duration_s": duration, "rate_hz": rate, "steps": n_steps, "backend": ctrl.backend, "windows": windows,
        "rss_growth_mb": last["rss_mb"] - first["rss_mb"],
        "theta_norm_max": max(w["theta_norm_max"] for w in windows), "theta_bar": theta_bar,
        "slowdown": last["step_us_median"] / first["step_us_median"] - 1.0,
        "e_max_last_window": last["e_max"], "wall_s": last["wall_s"],
        "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
    }
    checks = {
        "rss_flat": out["rss_growth_mb"] <= RSS_GROWTH_MB,
        "theta_bounded": bool(np.isfinite(out["theta_norm_max"])) and out["theta_norm_max"] <= THETA_MARGIN * theta_bar,
    }
    if check_timing:
        checks["no_slowdown"] = abs(out["slowdown"]) <= SLOWDOWN
    out["checks"], out["passed"] = checks, all(checks.values())
    if verbose:
        print(f"{n_steps} steps ({ctrl.backend} step) in {out['wall_s']:.0f} s wall; RSS growth after warm-up "
              f"{out['rss_growth_mb']:+.2f} MB (limit {RSS_GROWTH_MB}); max ‖θ̂‖ {out['theta_norm_max']:.3f} "
              f"(θ̄ {theta_bar:.3f}); step time last/first minute {out['slowdown']:+.1%} (median "
              f"{first['step_us_median']:.2f} -> {last['step_us_median']:.2f} us); load average "
              f"{' '.join(f'{x:.2f}' for x in out['load_average'] or ())}")
        print("checks: " + ", ".join(f"{k} {'pass' if v else 'FAIL'}" for k, v in checks.items()))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=3600.0, help="simulated time, s (default 3600)")
    p.add_argument("--rate", type=float, default=1000.0, help="loop rate, Hz (default 1000)")
    p.add_argument("--window", type=float, default=60.0, help="record period, s of simulated time (default 60)")
    p.add_argument("--backend", default="native", choices=("native", "python", "auto"))
    p.add_argument("--no-timing", action="store_true", help="do not check the step time (shared machines)")
    p.add_argument("--json", help="write the figures to this file")
    a = p.parse_args(argv)
    out = run(a.duration, a.rate, a.window, a.backend, check_timing=not a.no_timing)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0 if out["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
