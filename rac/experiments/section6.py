"""All of the paper's section 6: zero dynamics, the non-adaptive and Niemeyer–Slotine baselines, our law.

:func:`reproduce_all` runs every experiment, writes ``metrics.json`` (format
:data:`rac.experiments.metrics.METRICS_FORMAT`, documented in docs/metrics.md), one ``.npz`` per
closed-loop run, ``zero_dynamics.npz``, the figures (if matplotlib is installed) and
``report.md``. The experiments, by their metrics.json names:

* ``zero_dynamics`` (sections 5 and 6.3): the self-motion manifold through q0 traced by
  :func:`rac.analysis.zero_dynamics.trace_self_motion` over s in [−``zd_s_span``, ``zd_s_span``],
  the phase portrait v_s = λ N_Jᵀ∇H, its equilibria and their class, each class
  confirmed by simulating eq. (51) from beside the equilibrium, and the flow of eq. (51)
  from q0, for every H centre of ``zd_h_centers`` (the printed 0.8 and the 0.6 of
  section 6.3, erratum 6 of the report).
* ``nonadaptive`` (section 6.4): our law with adaptation off, θ̂ = (1, 1, 1, 1, 1) and
  w_t = 1 (so the ẇ/w term of eq. (27) vanishes), as printed.
* ``nonadaptive_true_theta``: the same with θ̂ = θ, to check section 6.4's "this steady
  state error would disappear if the actual parameters are used".
* ``ns_p5``, ``ns_p200`` (section 6.5): Niemeyer and Slotine's scheme with the printed
  K_D = 50 I and P = 5 I or 200 I, and λ_s = ``ns_lambda_s`` (5). ``ns_p5_printed``,
  ``ns_p200_printed``: the same with the printed λ_s = 50. With λ_s = 50, τ(0) = K_D q̇_r(0)
  ≈ 2.1 kN m (largest component; it does not depend on P) and |τ| peaks within the first
  millisecond, at ≈ 1.75e4 N m at 0.36 ms (P = 5) and ≈ 1.8e5 N m at 0.13 ms (P = 200),
  between two samples of the 1 ms output grid (which shows 4.9 and 21 kN m): the blocks'
  ``tau_peak`` resolves them (:mod:`rac.experiments.peaks`). These are not the "acceptable" torques
  of Fig. 8; λ_s = 5 keeps the error and parameter behaviour the text describes with
  torques of the order of our law's. Both are run and reported; nothing is tuned
  silently. Λ, never given, is γ I (``ns_Lambda``); ẋ_r uses the usual error sign
  (``ns_error_sign``; ``ns_printed_sign`` runs the printed sign to show that it diverges).
  These runs use the integrator ``ns_method`` (DOP853; see :class:`PaperConfig`).
* ``adaptive`` (section 6.6): unchanged from :func:`rac.experiments.paper.run_adaptive`;
  ``adaptive_no_sigma``: the same with σ0 = 0 (the text: "the controller works well
  without the σ term").
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np

from ..analysis import zero_dynamics as zd
from ..controllers import NiemeyerSlotineController
from ..controllers.weighting import Constant
from ..errors import RacError, SimulationDivergedError
from ..io import atomic_write_text, atomic_writer, check_output_dir
from ..progress import Progress
from ..robot import load_robot
from ..robot.rpr import RPRRegressor, from_paper, to_paper
from ..sim import PinocchioPlant, SimulationResult, simulate
from ..sim.limits import excursions_view, result_report
from ..task.objectives import paper_objective
from ..task.tasks import PlanarPosition
from . import paper as paper_mod
from .metrics import METRICS_FORMAT
from .paper import PaperConfig, adaptive_metrics, build_adaptive
from .peaks import torque_peak

#: closed-loop experiments in the order they run
RUNS = ("nonadaptive", "nonadaptive_true_theta", "ns_p5", "ns_p200", "ns_p5_printed", "ns_p200_printed",
        "ns_printed_sign", "adaptive", "adaptive_no_sigma")
#: every experiment name accepted by ``only``
EXPERIMENTS = ("zero_dynamics",) + RUNS
#: durations of ``--quick`` (s simulated per run)
QUICK_DURATION = 2.0
QUICK_ZD_DS = 0.02
#: the printed-sign run only needs to show its divergence
PRINTED_SIGN_DURATION = 3.0
JOINTS_PAPER = ("r1", "phi1", "phi2")


class UnknownExperimentError(RacError, ValueError):
    """A name given to ``only`` (``--only``) is not one of :data:`EXPERIMENTS`."""


@dataclass
class RunSpec:
    """One closed-loop experiment: its metrics.json name, a title, the builder and its gains."""

    name: str
    title: str
    build: Callable[[], tuple]
    gains: dict
    duration: float
    method: str | None = None  # integrator (None: the configuration's ``method``)


def _ns_builder(cfg: PaperConfig, P: float, lambda_s: float, error_sign: str):
    def build():
        robot = load_robot("rpr")
        task = PlanarPosition(robot, "ee")
        Lam = cfg.gamma if cfg.ns_Lambda is None else cfg.ns_Lambda
        ctrl = NiemeyerSlotineController(task, cfg.circle(), RPRRegressor(), K_D=cfg.ns_K_D, P=P, Lambda=Lam,
                                         lambda_s=lambda_s, error_sign=error_sign,
                                         theta_hat0=np.asarray(cfg.theta_hat0, dtype=float))
        plant = PinocchioPlant(robot, payload_mass=cfg.payload_change, payload_frame="ee", friction=cfg.friction)
        return ctrl, plant, from_paper(np.asarray(cfg.q0_paper, dtype=float))
    return build


def run_specs(cfg: PaperConfig) -> dict[str, RunSpec]:
    """The closed-loop experiments of section 6 for a configuration (see the module docstring)."""
    Lam = cfg.gamma if cfg.ns_Lambda is None else cfg.ns_Lambda

    def ns_gains(P, ls, sign):
        return {"K_D": cfg.ns_K_D, "P": P, "lambda_s": ls, "Lambda": Lam, "error_sign": sign,
                "f": "1/2 q^T q", "a_hat0": list(cfg.theta_hat0)}

    specs = {
        "nonadaptive": RunSpec(
            "nonadaptive", "non-adaptive law (section 6.4)",
            lambda: build_adaptive(cfg, adapt=False, theta_hat0=np.asarray(cfg.nonadaptive_theta_hat, float),
                                   weighting=Constant()),
            {"K_r": cfg.K_r, "gamma": cfg.gamma, "lam": cfg.lam, "theta_hat": list(cfg.nonadaptive_theta_hat),
             "w_t": 1.0, "adapt": False}, cfg.duration),
    }
    def true_theta_build():
        ctrl, plant, q0 = build_adaptive(cfg, adapt=False, weighting=Constant())
        ctrl.reset(plant.true_parameters(ctrl.regressor))  # the plant's θ (Table 1's unless payload_change)
        return ctrl, plant, q0

    specs["nonadaptive_true_theta"] = RunSpec(
        "nonadaptive_true_theta", "non-adaptive law with the true θ (section 6.4's last sentence)",
        true_theta_build,
        {"K_r": cfg.K_r, "gamma": cfg.gamma, "lam": cfg.lam, "theta_hat": "the plant's true θ",
         "w_t": 1.0, "adapt": False}, cfg.duration)
    for P, key in ((cfg.ns_P_low, "ns_p5"), (cfg.ns_P_high, "ns_p200")):
        specs[key] = RunSpec(key, f"Niemeyer–Slotine, P = {P:g} I, λ_s = {cfg.ns_lambda_s:g}",
                             _ns_builder(cfg, P, cfg.ns_lambda_s, cfg.ns_error_sign),
                             ns_gains(P, cfg.ns_lambda_s, cfg.ns_error_sign), cfg.duration, cfg.ns_method)
        if cfg.ns_lambda_s != cfg.ns_lambda_s_printed:
            specs[key + "_printed"] = RunSpec(
                key + "_printed", f"Niemeyer–Slotine, P = {P:g} I, printed λ_s = {cfg.ns_lambda_s_printed:g}",
                _ns_builder(cfg, P, cfg.ns_lambda_s_printed, cfg.ns_error_sign),
                ns_gains(P, cfg.ns_lambda_s_printed, cfg.ns_error_sign), cfg.duration, cfg.ns_method)
    specs["ns_printed_sign"] = RunSpec(
        "ns_printed_sign", "Niemeyer–Slotine with the printed sign of ẋ_r (P = 5 I, printed λ_s)",
        _ns_builder(cfg, cfg.ns_P_low, cfg.ns_lambda_s_printed, "printed"),
        ns_gains(cfg.ns_P_low, cfg.ns_lambda_s_printed, "printed"), min(cfg.duration, PRINTED_SIGN_DURATION),
        cfg.ns_method)
    specs["adaptive"] = RunSpec(
        "adaptive", "our adaptive law (section 6.6)", lambda: build_adaptive(cfg),
        {"K_r": cfg.K_r, "Gamma_inv": cfg.Gamma_inv, "gamma": cfg.gamma, "lam": cfg.lam,
         "theta_bar": cfg.theta_bar, "sigma0": cfg.sigma0, "sigma_width": cfg.sigma_width,
         "w_t": f"1 / ({cfg.k_exp:g} exp(-{cfg.b:g} t) + {cfg.k_pow:g} (t + 1)^-{cfg.c:g})"}, cfg.duration)
    no_sigma = replace(cfg, sigma0=0.0)
    specs["adaptive_no_sigma"] = RunSpec(
        "adaptive_no_sigma", "our adaptive law without the σ term (section 6.6: \"works well without\")",
        lambda: build_adaptive(no_sigma), dict(specs["adaptive"].gains, sigma0=0.0), cfg.duration)
    return specs


def run_metrics(res: SimulationResult, cfg: PaperConfig) -> dict:
    """The metrics of one run: the keys of ``experiments.adaptive`` plus a few more (docs/metrics.md)."""
    block = adaptive_metrics(res)
    q_paper = to_paper(res.q)
    en = np.linalg.norm(res.e, axis=1)
    per_s = []
    t_end = float(res.t[-1])
    for k in range(int(math.floor(t_end + 1e-9))):
        w = (res.t > k) & (res.t <= k + 1)
        if w.any():
            per_s.append(float(np.sqrt(np.mean(en[w] ** 2))))
    if "sigma" in res.signals:  # our law: how long σ of eq. (23) acted
        sig = res.signals["sigma"] > 0
        block["sigma_active_s"] = float(sig.sum() * cfg.output_period)
        block["sigma_first_t"] = float(res.t[np.argmax(sig)]) if sig.any() else None
    late = res.t >= 2.0
    if late.any():
        block["q_range_after_2s_paper"] = (q_paper[late].max(axis=0) - q_paper[late].min(axis=0)).tolist()
    near = np.abs(q_paper[:, 0] - cfg.h_r1_center) < 0.05
    block.update({
        "t_final": t_end,
        "r1_min": float(q_paper[:, 0].min()),
        "r1_max": float(q_paper[:, 0].max()),
        "t_r1_near_center": float(res.t[np.argmax(near)]) if near.any() else None,
        "e_rms_per_s": per_s,
        "theta_error_final": None if res.theta_true is None
        else float(np.linalg.norm(res.theta_hat[-1, :np.size(res.theta_true)] - res.theta_true)),
    })
    return block


def run_experiment(spec: RunSpec, cfg: PaperConfig, *, on_sample=None,
                   built: tuple | None = None) -> tuple[SimulationResult | None, dict, BaseException | None]:
    """Simulate one run: (result or None, metrics block, the exception that stopped it or None).

    A divergence is a result (``diverged``: time and reason, with the partial result); so is
    a KeyboardInterrupt (the partial result, ``interrupted``); the caller re-raises the latter.
    ``built``: the (controller, plant, q0) of ``spec.build()`` if already made.
    """
    ctrl, plant, q0 = built if built is not None else spec.build()
    failure = None
    try:
        if spec.name == "adaptive":  # exactly the section 6.6 run of rac.experiments.paper
            res = paper_mod.run_adaptive(cfg, on_sample=on_sample)
        else:
            res = simulate(ctrl, plant, q0, duration=spec.duration, output_period=cfg.output_period,
                           method=spec.method or cfg.method, rtol=cfg.rtol, atol=cfg.atol, substeps=cfg.substeps,
                           on_sample=on_sample)
    except (SimulationDivergedError, KeyboardInterrupt) as exc:
        failure, res = exc, getattr(exc, "partial", None)
    block = run_metrics(res, cfg) if res is not None and len(res) > 1 else {}
    if block and failure is None:  # the torque peak resolved, not read off the output grid
        block["tau_peak"] = torque_peak(spec.build, res, spec.method or cfg.method, cfg.rtol, cfg.atol,
                                        cfg.output_period)
    if res is not None:
        # the one limit report, per joint, as rac simulate's blocks (the recorder computes it for every result,
        # partial ones too); limit_excursions: its coarse figures in the old layout (deprecated duplicate)
        report = result_report(res, plant)
        block["limit_excursions"] = excursions_view(report)
        block["limits"] = report
    block["title"] = spec.title
    block["controller"] = type(ctrl).__name__
    block["gains"] = spec.gains
    block["duration"] = spec.duration
    block["method"] = spec.method or cfg.method
    if isinstance(failure, SimulationDivergedError):
        block["diverged"] = {"t": failure.t, "reason": failure.reason}
    elif failure is not None:
        block["interrupted"] = True
    return res, block, failure


# -- zero dynamics ------------------------------------------------------------------------
def self_motion_path(cfg: PaperConfig | None = None) -> zd.SelfMotionPath:
    """The traced self-motion manifold through the paper's q0 (``.as_dict()`` gives (s, q(s)) as data)."""
    cfg = cfg or PaperConfig()
    robot = load_robot("rpr")
    task = PlanarPosition(robot, "ee")
    return zd.trace_self_motion(task, from_paper(np.asarray(cfg.q0_paper, float)), s_max=cfg.zd_s_span,
                                ds=cfg.zd_ds)


def _q_paper_dict(q) -> dict:
    return dict(zip(JOINTS_PAPER, (float(v) for v in to_paper(np.asarray(q)))))


def zero_dynamics_analysis(cfg: PaperConfig, path: zd.SelfMotionPath | None = None) -> tuple[dict, dict]:
    """(metrics block, arrays) of the zero-dynamics study for every H centre of ``cfg.zd_h_centers``.

    The block's top level is the run for ``cfg.h_r1_center`` (the H of the closed-loop runs,
    traced first); ``by_h_center`` holds every centre, keyed by its value as text.
    """
    robot = load_robot("rpr")
    task = PlanarPosition(robot, "ee")
    path = path or self_motion_path(cfg)
    arrays = {"s": path.s, "q": path.q, "q_paper": to_paper(path.q)}
    centres = [cfg.h_r1_center] + [c for c in cfg.zd_h_centers if c != cfg.h_r1_center]
    by = {}
    q0 = from_paper(np.asarray(cfg.q0_paper, float))
    for hc in centres:
        H = paper_objective(hc, cfg.h_r1_weight, cfg.h_angle_weight)
        vs = zd.phase_portrait(path, H, cfg.lam)
        eqs = zd.find_equilibria(task, path, H, cfg.lam)
        n_a = n_b = 0
        rows = []
        for e in eqs:
            check = zd.check_equilibrium_by_simulation(task, path, e, H, cfg.lam)
            if e.stable:
                n_a += 1
                label = f"A{n_a}"
            else:
                n_b += 1
                label = f"B{n_b}"
            rows.append({"label": label, "s": e.s, "q": _q_paper_dict(e.q), "stable": e.stable,
                         "dv_s_ds": e.slope, "v_s_abs": e.v_s, "within_joint_range": e.within_limits,
                         "simulated_stable": check["stable"], "simulation": check})
        t_flow = 30.0
        tt, qq = zd.simulate_zero_dynamics(task, H, cfg.lam, q0, t_flow)
        q_end = qq[-1]
        nearest = min(rows, key=lambda r: np.linalg.norm(to_paper(q_end) - np.array(list(r["q"].values())))) \
            if rows else None
        by[f"{hc:g}"] = {
            "h_center": hc, "lambda": cfg.lam,
            "v_s_at_q0": float(vs[int(np.argmin(np.abs(path.s)))]),
            "equilibria": rows,
            "flow_from_q0": {"duration": t_flow, "q_final": _q_paper_dict(q_end),
                             "settles_at": None if nearest is None else nearest["label"],
                             "task_drift": float(np.linalg.norm(task.value(q_end) - path.x0))},
        }
        arrays[f"v_s_h{hc:g}"] = vs
        arrays[f"flow_t_h{hc:g}"] = tt
        arrays[f"flow_q_h{hc:g}"] = qq
    main = by[f"{cfg.h_r1_center:g}"]
    block = {
        "h_center": cfg.h_r1_center,
        "equilibria": main["equilibria"],
        "flow_from_q0": main["flow_from_q0"],
        "v_s_at_q0": main["v_s_at_q0"],
        "x0": path.x0.tolist(),
        "s_range": [float(path.s[0]), float(path.s[-1])],
        "ds": cfg.zd_ds,
        "residual_max": path.residual_max,
        "stop_reasons": path.stop_reasons,
        "by_h_center": by,
    }
    return block, arrays


# -- the whole of section 6 -------------------------------------------------------------------
def quick_config(cfg: PaperConfig) -> PaperConfig:
    """``cfg`` with every run shortened for a smoke test (``--quick``)."""
    return replace(cfg, duration=min(cfg.duration, QUICK_DURATION), zd_ds=max(cfg.zd_ds, QUICK_ZD_DS))


def reproduce_all(out: str | Path, cfg: PaperConfig | None = None, *, quick: bool = False,
                  only=None, figures: bool = True, report: bool = True, save_results: bool = True,
                  say: Callable[[str], None] | None = None, live: bool = False, on_sample=None,
                  on_sample_runs=None) -> dict:
    """Run section 6 and write metrics.json, the ``.npz`` files, the figures and report.md into ``out``.

    Args:
        out: output directory (created).
        cfg: settings (default :class:`PaperConfig`).
        quick: shorten every run (:func:`quick_config`).
        only: names from :data:`EXPERIMENTS` to run (default all).
        figures: write the PNG figures (needs matplotlib; skipped with a message otherwise).
        report: write report.md.
        save_results: write one ``.npz`` per run and ``zero_dynamics.npz``.
        say: where progress lines go (default: nowhere): one line as each experiment starts
            and ends.
        live: also show the simulated time during each run (:class:`rac.progress.Progress`,
            on stderr, only if it is a terminal).
        on_sample: also called as ``on_sample(t, sample)`` at each sample of every run (or of
            the runs named in ``on_sample_runs``; ``rac reproduce --view`` streams our law's).

    Returns:
        The metrics dict (also written). ``metrics["figures"]`` lists the PNGs written, or
        says why there are none.

    Raises:
        UnknownExperimentError: an unknown name in ``only``.
        OutputPathError: ``out`` cannot be a writable directory (checked before any run).
        SimulationDivergedError: the adaptive run diverged (after everything was written);
            a diverging baseline is recorded as a result instead.
        KeyboardInterrupt: after writing what was computed (metrics.json with ``"complete": false``
            and the ``.npz`` files; no figures or report).
    """
    cfg = cfg or PaperConfig()
    if quick:
        cfg = quick_config(cfg)
    names = list(EXPERIMENTS) if not only else list(only)
    bad = [n for n in names if n not in EXPERIMENTS]
    if bad:
        raise UnknownExperimentError(f"unknown experiment(s) {', '.join(map(repr, bad))} in only; "
                                     f"allowed: {', '.join(EXPERIMENTS)}")
    say = say or (lambda _msg: None)
    out = check_output_dir(out, "out")
    t0 = time.perf_counter()
    specs = run_specs(cfg)
    todo = [n for n in EXPERIMENTS if n in names and (n == "zero_dynamics" or n in specs)]
    for n in names:
        if n not in todo:
            say(f"{n}: not run, its gains equal those of {n.replace('_printed', '')} (ns_lambda_s = "
                f"ns_lambda_s_printed)")
    built = {n: specs[n].build() for n in todo if n in specs}  # validates every setting before any run
    out.mkdir(parents=True, exist_ok=True)
    experiments, results, zd_block, zd_arrays = {}, {}, None, None
    adaptive_failure = interrupted = None
    for k, name in enumerate(todo, 1):
        w0 = time.perf_counter()
        if name == "zero_dynamics":
            say(f"[{k}/{len(todo)}] zero dynamics (sections 5, 6.3): tracing the self-motion manifold ...")
            try:
                zd_block, zd_arrays = zero_dynamics_analysis(cfg)
            except KeyboardInterrupt as exc:
                interrupted = exc
                break
            labels = ", ".join(f"{e['label']} r1 = {e['q']['r1']:.3f}" for e in zd_block["equilibria"])
            say(f"      done in {time.perf_counter() - w0:.1f} s: {labels}")
            if save_results:
                with atomic_writer(out / "zero_dynamics.npz") as f:
                    np.savez_compressed(f, **zd_arrays)
            continue
        spec = specs[name]
        say(f"[{k}/{len(todo)}] {name}: {spec.title}, {spec.duration:g} s simulated ...")
        with Progress(f"[{k}/{len(todo)}] {name}", spec.duration, enabled=None if live else False) as progress:
            extra = on_sample if on_sample_runs is None or name in on_sample_runs else None

            def each(t, sample, progress=progress, extra=extra):
                progress(t, sample)
                if extra is not None:
                    extra(t, sample)
            res, block, failure = run_experiment(spec, cfg, on_sample=each, built=built[name])
        experiments[name] = block
        if res is not None:
            results[name] = res
            if save_results:
                res.save(out / f"{name}.npz")
        if isinstance(failure, KeyboardInterrupt):
            interrupted = failure
            say(f"      interrupted at t = {res.t[-1] if res is not None and len(res) else 0:.4g} s "
                f"(partial result kept)")
            break
        if "diverged" in block:
            say(f"      diverged at t = {block['diverged']['t']:.4g} s: {block['diverged']['reason']} "
                f"(partial result kept)")
            if name == "adaptive":
                adaptive_failure = failure
        else:
            say(f"      done in {time.perf_counter() - w0:.1f} s: max |e| = {block.get('e_max', float('nan')):.3g} m, "
                f"|e| at the end = {block.get('e_final', float('nan')):.3g} m")
    metrics = {
        "format": METRICS_FORMAT,
        "paper": "Luo, Ahmad, Zribi, Adaptive control of kinematically redundant robots, TR-EE 92-22, 1992",
        "quick": bool(quick),
        "config": cfg.to_dict(),
        "experiments": experiments,
    }
    if zd_block is not None:
        metrics["zero_dynamics"] = zd_block
    if interrupted is not None:  # stop soon: keep what was computed, draw nothing more
        figures = report = False
        metrics["figures"] = {"skipped": "the run was interrupted"}
    if figures:
        try:
            from ..viz.figures import write_figures
        except ImportError as exc:
            metrics["figures"] = {"skipped": f"matplotlib is not installed ({exc}); install it with "
                                             "pip install 'rac[plots]' to get the figures"}
            say(f"figures skipped: {metrics['figures']['skipped']}")
        else:
            say("writing figures ...")
            files = write_figures(out, results, zd_arrays, metrics)
            metrics["figures"] = {"files": [p.name for p in files]}
    metrics["total_wall_time_s"] = time.perf_counter() - t0
    failure = interrupted or adaptive_failure
    metrics["complete"] = failure is None
    if failure is not None:
        metrics["reason"] = str(failure) if isinstance(failure, SimulationDivergedError) else \
            "interrupted (KeyboardInterrupt)"
    atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    if report:
        from .report import write_report
        write_report(metrics, out / "report.md")
        say(f"wrote {out / 'report.md'}")
    if failure is not None:
        raise failure
    return metrics


def reproduce(out: str | Path, cfg: PaperConfig | None = None, save_results: bool = True, on_sample=None) -> dict:
    """Run only the section 6.6 experiment and write ``out/metrics.json`` (and ``out/adaptive.npz``).

    The same as :func:`rac.experiments.section6.reproduce_all` with ``only=["adaptive"]``
    and no figures or report (``on_sample(t, sample)``: see :func:`rac.simulate`). If the
    run diverges or is interrupted (KeyboardInterrupt), the partial result and its metrics
    (``"complete": false`` with the reason; ``diverged``: time and reason) are still
    written, then the exception is raised again.
    """
    return reproduce_all(out, cfg, only=["adaptive"], figures=False, report=False, save_results=save_results,
                         on_sample=on_sample)
