"""The ``rac reproduce`` command."""

from __future__ import annotations

import json
from dataclasses import fields

from ..errors import SimulationDivergedError
from ..sim.integrate import DEFAULT_METHOD, METHODS
from ._args import finite_float, fraction, nonnegative_float, positive_float, positive_int

#: the files a reproduce run writes in --out (besides the manifest run.json)
OUTPUTS = ("metrics.json", "adaptive.npz")


def add_parser(sub) -> None:
    p = sub.add_parser("reproduce", help="run the paper's section 6.6 experiment and write metrics.json")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--duration", type=positive_float, help="simulated time, s (default 10)")
    p.add_argument("--gamma", type=positive_float, help="gamma of eq. (9), 1/s (default 10; not given in the paper)")
    p.add_argument("--h-r1-center", dest="h_r1_center", type=nonnegative_float,
                   help="r1 centre of H (default 0.6; the paper prints 0.8, ERRATA item 6)")
    p.add_argument("--sigma-width", dest="sigma_width", type=fraction,
                   help="ramp width of sigma as a fraction of theta_bar, in [0, 1) "
                        "(0 = eq. (23) exactly; default 0.01)")
    p.add_argument("--method", choices=list(METHODS) + ["dopri5"], help=f"integrator (default {DEFAULT_METHOD})")
    p.add_argument("--rtol", type=positive_float,
                   help="relative tolerance of the error-controlled integrators (default 1e-7)")
    p.add_argument("--substeps", type=positive_int, help="rk4 steps per 1 ms output period (default 1)")
    p.add_argument("--payload-change", dest="payload_change", type=finite_float, help="extra load in the plant, kg")
    p.add_argument("--friction", type=nonnegative_float, help="plant joint viscous friction, N m s/rad")
    p.set_defaults(func=run)


def run(a) -> int:
    from ..experiments.paper import PaperConfig, build_adaptive, reproduce
    from ..io import RunManifest, check_output_dir, make_output_dir
    from ..progress import Progress
    from ..sim._guards import check_memory

    cfg = PaperConfig()
    for f in fields(PaperConfig):
        val = getattr(a, f.name, None)
        if val is not None:
            setattr(cfg, f.name, val)
    # everything that can be checked is checked before anything is written
    out = check_output_dir(a.out, "--out")
    ctrl, _, _ = build_adaptive(cfg)
    check_memory(ctrl, cfg.duration, cfg.output_period)
    make_output_dir(out, "--out")

    manifest = RunManifest(out, "rac " + " ".join(getattr(a, "argv", [])), OUTPUTS)
    manifest.start()
    quiet = getattr(a, "quiet", False)
    progress = Progress("paper run (section 6.6)", cfg.duration, enabled=False if quiet else None)
    progress.note(f"starting, {cfg.duration:g} s to simulate ...")
    try:
        with progress:
            m = reproduce(out, cfg, on_sample=progress)
    except (SimulationDivergedError, KeyboardInterrupt) as exc:
        reason = str(exc) if isinstance(exc, SimulationDivergedError) else "interrupted (KeyboardInterrupt)"
        manifest.finish(False, reason)
        exc.rac_note = f"what it computed is in {out} (marked \"complete\": false)"  # rac.cli appends it
        raise
    manifest.finish(True)
    ad = m["experiments"]["adaptive"]
    print(json.dumps(ad, indent=2))
    print(f"wrote {out / 'metrics.json'} and {out / 'adaptive.npz'}")
    return 0
