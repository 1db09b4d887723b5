"""The Monte Carlo of docs/update-laws.md: does each law keep every link's estimate realisable?

The RPR arm, the paper's circle and gains (K_r = 50, Γ⁻¹ = γ, γ = 10, λ = -1, the paper's H) with
w_t = 1 and no σ-modification, the standard parameters (10 per body, ``PinocchioRegressor(rpr,
base=False)``), a sampled loop at 1 kHz for ``--duration`` s. θ̂(0) is drawn per run: for each body a
random realisable pseudo-inertia J = A Aᵀ (A with standard normal entries, scaled by 0.5), so every run
starts realisable. For the Euclidean gradient law (``"gradient"``) and the natural-gradient law
(``"consistent"``) from the same θ̂(0): the number of runs whose every body keeps λ_min(Ĵ_i) > 0 at every
sample, and the median RMS tracking error over the last ``--window`` s (default 5).
Usage: ``python scripts/tools/consistent_monte_carlo.py [--runs 100] [--duration 10] [--gain 5] [--csv F]``;
``--csv`` writes one row per run and law (run, law, realisable, rms_m, min_margin), the table the page's
figures are read from (docs/update-laws/monte_carlo.csv; a test reruns some of its runs).
"""

from __future__ import annotations

import argparse

import numpy as np

import rac
from rac.controllers.update_laws import _L_PINV, realisability_margin
from rac.controllers.weighting import Constant
from rac.errors import SimulationDivergedError
from rac.experiments.paper import PaperConfig
from rac.robot.rpr import from_paper
from rac.task.objectives import paper_objective


def random_theta(rng, n_bodies: int) -> np.ndarray:
    parts = []
    for _ in range(n_bodies):
        A = 0.5 * rng.standard_normal((4, 4))
        parts.append(_L_PINV @ (A @ A.T).ravel())
    return np.concatenate(parts)


def draws(n: int, seed: int = 0) -> list[np.ndarray]:
    """The θ̂(0) of runs 0 … n-1 (drawn in order from ``default_rng(seed)``)."""
    rng = np.random.default_rng(seed)
    return [random_theta(rng, 3) for _ in range(n)]


def one(law: str, theta0: np.ndarray, gain: float, duration: float, window: float = 1.0) -> tuple[bool, float, float]:
    """(realisable at every sample, RMS |e| over the last ``window`` s (inf if the run diverged), the smallest
    λ_min(Ĵ_i) over the run)."""
    cfg = PaperConfig()
    robot = rac.load_robot("rpr")
    task = rac.PlanarPosition(robot, "ee")
    reg = rac.PinocchioRegressor(robot, base=False)
    ctrl = rac.AdaptiveController(task, cfg.circle(), reg, K_r=cfg.K_r, Gamma_inv=gain, gamma=cfg.gamma, lam=cfg.lam,
                                  objective=paper_objective(cfg.h_r1_center, cfg.h_r1_weight, cfg.h_angle_weight),
                                  weighting=Constant(), theta_hat0=theta0, law=law)
    plant = rac.PinocchioPlant(robot)
    q0 = from_paper(np.asarray(cfg.q0_paper, dtype=float))
    try:
        res = rac.simulate_sampled(ctrl, plant, q0, duration=duration, dt=1e-3)
    except SimulationDivergedError as exc:
        res = exc.partial
    margins = np.array([realisability_margin(th) for th in res.theta_hat])
    en = np.linalg.norm(res.e, axis=1)
    last = res.t >= res.t[-1] - window
    done = bool(res.info["complete"])
    return bool(done and (margins > 0).all()), float(np.sqrt(np.mean(en[last] ** 2))) if done else np.inf, float(
        margins.min())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--window", type=float, default=5.0, help="RMS window at the end of each run, s")
    ap.add_argument("--gain", type=float, default=5.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--csv", default=None, help="write each run's figures to this CSV file")
    args = ap.parse_args()
    stats = {"gradient": [], "consistent": []}
    for k, theta0 in enumerate(draws(args.runs, args.seed)):
        for law in stats:
            stats[law].append(one(law, theta0, args.gain, args.duration, args.window))
        if (k + 1) % 10 == 0:
            print(f"{k + 1} runs: " + ", ".join(f"{law} {sum(r[0] for r in v)} realisable" for law, v in stats.items()),
                  flush=True)
    if args.csv:
        from rac.io import atomic_write_text

        lines = ["run,law,realisable,rms_m,min_margin"]
        lines += [f"{k},{law},{int(r[0])},{r[1]!r},{r[2]!r}" for law, v in stats.items() for k, r in enumerate(v)]
        atomic_write_text(args.csv, "\n".join(lines) + "\n")
    for law, v in stats.items():
        ok = sum(r[0] for r in v)
        rms = np.array([r[1] for r in v])
        print(f"{law:10s} runs realisable at every sample: {ok}/{len(v)}; median RMS |e| last {args.window:g} s = "
              f"{np.median(rms):.3e} m; diverged: {int(np.isinf(rms).sum())}; "
              f"smallest margin min over runs = {min(r[2] for r in v):.3g}", flush=True)


if __name__ == "__main__":
    main()
