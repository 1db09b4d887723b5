"""Section 6.2/6.6 of the paper: the adaptive run on the RPR arm.

Every value the paper gives is used as printed; where it is silent or contradicts
itself, the choice is a field of :class:`PaperConfig` (and written to metrics.json):

* γ (eq. (9)) is never given: ``gamma = 10`` 1/s.
* The circle is "radius 0.2 m passing through (0.83, 0.19), traced in 5 s": rac
  starts it at that point at t = 0 (angle 0 seen from the centre, so the centre is
  (0.63, 0.19)) and runs counter-clockwise. K(q0) = (0.8294, 0.1933), so the
  initial error is 3.3 mm. The run lasts two laps (10 s).
* H (ERRATA item 6): section 6.1 prints ½[100(r1 - 0.8)² + φ1² + φ2²], section 6.3
  uses (r1 - 0.6) and the text says r1 settles at 0.6. Default 0.6 (``h_r1_center``);
  with 0.8, r1 settles near 0.78 instead.
* eq. (23)'s σ jumps at ‖θ̂‖ = θ̄. In this run ‖θ̂‖ reaches θ̄ = 7 within 0.03 s and
  the jump makes θ̂ slide on that sphere, which no error-controlled integrator
  follows (the step collapses to ~5e-7 s). ``sigma_width = 0.01`` lets σ rise from 0
  at 0.99 θ̄ to σ0 at θ̄ instead (eq. (23) unchanged above θ̄); since 0.99 θ̄ = 6.93 >
  ‖θ‖ = 6.84, Theorem 1's bound on V̇ is unchanged.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..controllers import AdaptiveController
from ..controllers.weighting import PaperWeighting
from ..robot import load_robot
from ..robot.rpr import Q0_PAPER, RPRRegressor, from_paper, to_paper
from ..sim import DEFAULT_METHOD, PinocchioPlant, SimulationResult, simulate
from ..task.objectives import paper_objective
from ..task.tasks import PlanarPosition
from ..task.trajectories import Circle
from .metrics import RMS_WINDOW, rms_window


@dataclass
class PaperConfig:
    """Settings of the paper's adaptive run (section 6.6); SI units, paper's joint order for q0."""

    # path (section 6.2)
    circle_point: tuple = (0.83, 0.19)
    circle_radius: float = 0.2
    circle_period: float = 5.0
    circle_start_angle: float = 0.0
    circle_clockwise: bool = False
    duration: float = 10.0
    q0_paper: tuple = tuple(Q0_PAPER)
    # gains (section 6.6)
    K_r: float = 50.0
    Gamma_inv: float = 5.0
    gamma: float = 10.0
    lam: float = -1.0
    theta_bar: float = 7.0
    sigma0: float = 20.0
    sigma_width: float = 0.01
    theta_hat0: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)
    # weighting w_t^-1 = k_exp exp(-b t) + k_pow (t + 1)^-c
    # (section 6.6; values in rac.controllers.weighting.PaperWeighting)
    b: float = PaperWeighting.b
    c: float = PaperWeighting.c
    k_exp: float = PaperWeighting.k_exp
    k_pow: float = PaperWeighting.k_pow
    # objective H (section 6.1, ERRATA item 6)
    h_r1_center: float = 0.6
    h_r1_weight: float = 100.0
    h_angle_weight: float = 1.0
    # plant
    payload_change: float = 0.0
    friction: float = 0.0
    # non-adaptive run (section 6.4): adaptation off, theta_hat = (1, 1, 1, 1, 1), w_t = 1
    nonadaptive_theta_hat: tuple = (1.0, 1.0, 1.0, 1.0, 1.0)
    # Niemeyer and Slotine's scheme (section 6.5; see rac.experiments.section6 for the choices)
    ns_K_D: float = 50.0
    ns_P_low: float = 5.0
    ns_P_high: float = 200.0
    ns_lambda_s_printed: float = 50.0
    ns_lambda_s: float = 5.0
    ns_Lambda: float | None = None  # None: Λ = gamma I (never given in the paper)
    ns_error_sign: str = "usual"
    # the NS runs' integrator (None: ``method``). With the printed λ_s = 50 the first 1.5 ms are very stiff
    # (|τ| up to 21 kN m): LSODA's step falls to 5e-7 s there and rac's stall guard stops the run, while
    # DOP853 crosses the transient (rtol 1e-7 and 1e-8 agree to four digits)
    ns_method: str | None = "DOP853"
    # zero dynamics (sections 5 and 6.3)
    zd_s_span: float = 7.0
    zd_ds: float = 0.01
    zd_h_centers: tuple = (0.6, 0.8)
    # integration
    method: str = DEFAULT_METHOD
    substeps: int = 1
    rtol: float = 1e-7
    atol: float = 1e-9
    output_period: float = 1e-3

    def circle(self) -> Circle:
        return Circle.through(self.circle_point, self.circle_radius, self.circle_period,
                              start_angle=self.circle_start_angle, clockwise=self.circle_clockwise)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["circle_center"] = list(self.circle().center)
        d["h"] = {"center_paper_order": [self.h_r1_center, 0.0, 0.0],
                  "weights_paper_order": [self.h_r1_weight, self.h_angle_weight, self.h_angle_weight]}
        d["joint_order"] = "metrics use the paper's order q = (r1, phi1, phi2), theta = (theta1..theta5)"
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


def build_adaptive(cfg: PaperConfig, adapt: bool = True, theta_hat0=None, weighting=None, law="gradient"):
    """(controller, plant, q0 in rac's order) for the paper's run (``law``: the update law,
    :mod:`rac.controllers.update_laws`; the paper's is ``"gradient"``)."""
    robot = load_robot("rpr")
    task = PlanarPosition(robot, "ee")
    obj = paper_objective(cfg.h_r1_center, cfg.h_r1_weight, cfg.h_angle_weight)
    ctrl = AdaptiveController(
        task, cfg.circle(), RPRRegressor(),
        K_r=cfg.K_r, Gamma_inv=cfg.Gamma_inv, gamma=cfg.gamma, lam=cfg.lam, objective=obj,
        weighting=weighting if weighting is not None else PaperWeighting(cfg.b, cfg.c, cfg.k_exp, cfg.k_pow),
        theta_bar=cfg.theta_bar, sigma0=cfg.sigma0, sigma_width=cfg.sigma_width,
        theta_hat0=np.asarray(cfg.theta_hat0 if theta_hat0 is None else theta_hat0, dtype=float), adapt=adapt,
        law=law,
    )
    plant = PinocchioPlant(robot, payload_mass=cfg.payload_change, payload_frame="ee", friction=cfg.friction)
    return ctrl, plant, from_paper(np.asarray(cfg.q0_paper, dtype=float))


def run_adaptive(cfg: PaperConfig | None = None, on_sample=None) -> SimulationResult:
    """Simulate the section 6.6 run (``on_sample(t, sample)``: see :func:`rac.simulate`)."""
    cfg = cfg or PaperConfig()
    ctrl, plant, q0 = build_adaptive(cfg)
    return simulate(ctrl, plant, q0, duration=cfg.duration, output_period=cfg.output_period,
                    method=cfg.method, rtol=cfg.rtol, atol=cfg.atol, substeps=cfg.substeps, on_sample=on_sample)


def adaptive_metrics(res: SimulationResult, window: float = RMS_WINDOW) -> dict:
    """The ``experiments.adaptive`` block of metrics.json (see docs/metrics.md).

    ``e_rms_last_5s`` is the RMS of |e| over the last ``window`` s, or over the whole run
    if it is shorter (``--quick``: 2 s); ``e_rms_window_s`` is the span it covers.
    """
    en = np.linalg.norm(res.e, axis=1)
    last, span = rms_window(res.t, window)
    thn = np.linalg.norm(res.theta_hat, axis=1)
    dV = np.diff(res.V)
    q_paper = to_paper(res.q)
    return {
        "e_max": float(en.max()),
        "e_final": float(en[-1]),
        "e_rms_last_5s": float(np.sqrt(np.mean(en[last] ** 2))),
        "e_rms_window_s": span,
        "r1_final": float(q_paper[-1, 0]),
        "q_final_paper": q_paper[-1].tolist(),
        "theta_hat_final": res.theta_hat[-1].tolist(),
        "theta_true": None if res.theta_true is None else res.theta_true.tolist(),
        "theta_hat_norm_max": float(thn.max()),
        "tau_max": float(np.nanmax(np.abs(res.tau))),
        "lyapunov_initial": float(res.V[0]),
        "lyapunov_final": float(res.V[-1]),
        "lyapunov_increase_max": float(max(0.0, np.nanmax(dV))) if dV.size else 0.0,
        "joint_limit_violations": int(res.joint_limit_violations),
        "wall_time_s": float(res.info.get("wall_time_s", float("nan"))),
        "integrator_steps": int(res.info.get("steps_accepted", 0)),
    }
