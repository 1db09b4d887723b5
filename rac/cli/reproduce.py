"""The ``rac reproduce`` command: all of the paper's section 6 (see :mod:`rac.experiments.section6`)."""

from __future__ import annotations

import sys
from dataclasses import fields

from ..errors import SimulationDivergedError
from ..experiments.section6 import EXPERIMENTS, RUNS
from ..sim.integrate import DEFAULT_METHOD, METHODS
from ._args import finite_float, fraction, nonnegative_float, positive_float, positive_int
from ._view import add_view_argument, paper_view

#: the rac files a reproduce run writes in --out (besides the manifest run.json, report.md and the figures)
OUTPUTS = ("metrics.json", "zero_dynamics.npz") + tuple(f"{name}.npz" for name in RUNS)


def add_parser(sub) -> None:
    p = sub.add_parser("reproduce", help="run the paper's section 6 (zero dynamics, baselines, our law): "
                       "metrics.json, figures, report.md")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--quick", action="store_true", help="shorten every run (2 s) for a smoke test")
    p.add_argument("--only", nargs="+", metavar="NAME", choices=EXPERIMENTS,
                   help="run only these experiments: " + ", ".join(EXPERIMENTS) + " (default: all)")
    p.add_argument("--no-figures", dest="no_figures", action="store_true", help="do not write the PNG figures")
    p.add_argument("--duration", type=positive_float, help="simulated time of each run, s (default 10)")
    p.add_argument("--gamma", type=positive_float, help="gamma of eq. (9), 1/s (default 10; not given in the paper)")
    p.add_argument("--h-r1-center", dest="h_r1_center", type=nonnegative_float,
                   help="r1 centre of H (default 0.6; the paper prints 0.8, see the report's errata)")
    p.add_argument("--sigma-width", dest="sigma_width", type=fraction,
                   help="ramp width of sigma as a fraction of theta_bar, in [0, 1) "
                        "(0 = eq. (23) exactly; default 0.01)")
    p.add_argument("--ns-lambda-s", dest="ns_lambda_s", type=positive_float,
                   help="lambda_s of the Niemeyer-Slotine runs ns_p5/ns_p200 (default 5; printed 50)")
    p.add_argument("--ns-Lambda", dest="ns_Lambda", type=positive_float,
                   help="Lambda of the Niemeyer-Slotine scheme, 1/s (default gamma; not given in the paper)")
    p.add_argument("--ns-error-sign", dest="ns_error_sign", choices=["usual", "printed"],
                   help="sign of the error in x_r of the Niemeyer-Slotine runs (default usual; the paper prints the "
                        "other, which diverges)")
    p.add_argument("--method", choices=list(METHODS) + ["dopri5"],
                   help=f"integrator of our law's runs (default {DEFAULT_METHOD})")
    p.add_argument("--ns-method", dest="ns_method", choices=list(METHODS) + ["dopri5"],
                   help="integrator of the Niemeyer-Slotine runs (default DOP853: their first ms is very stiff)")
    p.add_argument("--rtol", type=positive_float,
                   help="relative tolerance of the error-controlled integrators (default 1e-7)")
    p.add_argument("--substeps", type=positive_int, help="rk4 steps per 1 ms output period (default 1)")
    p.add_argument("--payload-change", dest="payload_change", type=finite_float, help="extra load in the plant, kg")
    p.add_argument("--friction", type=nonnegative_float, help="plant joint viscous friction, N m s/rad")
    add_view_argument(p)
    p.set_defaults(func=run)


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run(a) -> int:
    from ..experiments.metrics import rms_window_s
    from ..experiments.paper import PaperConfig, build_adaptive
    from ..experiments.section6 import reproduce_all
    from ..io import RunManifest, check_output_dir, make_output_dir
    from ..sim._guards import check_memory

    cfg = PaperConfig()
    for f in fields(PaperConfig):
        val = getattr(a, f.name, None)
        if val is not None:
            setattr(cfg, f.name, val)
    # everything that can be checked is checked before anything is written
    out = check_output_dir(a.out, "--out")
    ctrl, _, _ = build_adaptive(cfg)
    check_memory(ctrl, cfg.duration, cfg.output_period)  # per run; the runs are recorded one after another
    view = paper_view(a, cfg)
    make_output_dir(out, "--out")

    manifest = RunManifest(out, "rac " + " ".join(getattr(a, "argv", [])), OUTPUTS)
    manifest.start()
    quiet = getattr(a, "quiet", False)
    terminal = not quiet and sys.stderr.isatty()  # progress is for a terminal (as rac.progress.Progress)
    try:
        m = reproduce_all(out, cfg, quick=a.quick, only=a.only, figures=not a.no_figures,
                          say=_say if terminal else None, live=not quiet,
                          on_sample=view.chain(None), on_sample_runs=("adaptive",))  # the viewer shows our law
    except (SimulationDivergedError, KeyboardInterrupt) as exc:
        reason = str(exc) if isinstance(exc, SimulationDivergedError) else "interrupted (KeyboardInterrupt)"
        manifest.finish(False, reason)
        exc.rac_note = f"what it computed is in {out} (marked \"complete\": false)"  # rac.cli appends it
        raise
    manifest.finish(True)
    view.finish()
    skipped = m.get("figures", {}).get("skipped")
    if skipped and not a.no_figures and not terminal:  # on a terminal the progress lines said it
        print(f"rac: figures skipped: {skipped}", file=sys.stderr)
    for name, blk in m["experiments"].items():
        state = f"diverged at t = {blk['diverged']['t']:.3g} s" if "diverged" in blk else "complete"
        print(f"{name:24s} max |e| = {blk.get('e_max', float('nan')):.3g} m, RMS |e| last {rms_window_s(blk):.3g} s "
              f"= {blk.get('e_rms_last_5s', float('nan')):.3g} m, r1 at the end = "
              f"{blk.get('r1_final', float('nan')):.3f} m ({state})")
    written = ["metrics.json"] + (["report.md"] if (out / "report.md").exists() else [])
    print(f"wrote {', '.join(str(out / w) for w in written)} and the .npz files"
          + (f" and {len(m['figures']['files'])} figures" if "files" in m.get("figures", {}) else ""))
    return 0
