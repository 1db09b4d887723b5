"""The ``rac reproduce`` command."""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path
import sys

from ..errors import RacError
from ..sim.integrate import DEFAULT_METHOD, METHODS
from ..viz.live import add_view_argument, paper_view


def add_parser(sub) -> None:
    p = sub.add_parser("reproduce", help="run the paper's section 6.6 experiment and write metrics.json")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--duration", type=float, help="simulated time, s (default 10)")
    p.add_argument("--gamma", type=float, help="gamma of eq. (9), 1/s (default 10; not given in the paper)")
    p.add_argument("--h-r1-center", dest="h_r1_center", type=float,
                   help="r1 centre of H (default 0.6; the paper prints 0.8, ERRATA item 6)")
    p.add_argument("--sigma-width", dest="sigma_width", type=float,
                   help="ramp width of sigma as a fraction of theta_bar (0 = eq. (23) exactly; default 0.01)")
    p.add_argument("--method", choices=list(METHODS) + ["dopri5"], help=f"integrator (default {DEFAULT_METHOD})")
    p.add_argument("--rtol", type=float, help="relative tolerance of the error-controlled integrators (default 1e-7)")
    p.add_argument("--substeps", type=int, help="rk4 steps per 1 ms output period (default 1)")
    p.add_argument("--payload-change", dest="payload_change", type=float, help="extra load in the plant, kg")
    p.add_argument("--friction", type=float, help="plant joint viscous friction, N m s/rad")
    add_view_argument(p)
    p.set_defaults(func=run)


def run(a) -> int:
    from ..experiments.paper import PaperConfig, reproduce

    cfg = PaperConfig()
    for f in fields(PaperConfig):
        val = getattr(a, f.name, None)
        if val is not None:
            setattr(cfg, f.name, val)
    print(f"running the paper's adaptive run (section 6.6), {cfg.duration} s simulated ...", flush=True)
    view = paper_view(a, cfg)
    try:
        m = reproduce(a.out, cfg, on_sample=view.on_sample)
    except RacError:
        print(f"the run diverged; its partial result and metrics are in {a.out}", file=sys.stderr)
        raise
    view.finish()
    ad = m["experiments"]["adaptive"]
    print(json.dumps(ad, indent=2))
    out = Path(a.out)
    print(f"wrote {out / 'metrics.json'} and {out / 'adaptive.npz'}")
    return 0
