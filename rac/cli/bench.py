"""The ``rac bench`` command."""

from __future__ import annotations

from ._args import positive_int


def add_parser(sub) -> None:
    p = sub.add_parser("bench", help="time step/evaluate against rnea (Python and native), the sampled loop end "
                       "to end, the paper run")
    p.add_argument("--repeat", type=positive_int, default=2000,
                   help="calls per timing batch (best of 7 batches, best of 3 rounds)")
    p.add_argument("--no-sim", action="store_true", help="skip the paper runs")
    p.add_argument("--no-e2e", dest="no_e2e", action="store_true",
                   help="skip the end-to-end table (Panda 1 kHz 10 s on each plant and backend, driver overhead, "
                        "start-up)")
    p.add_argument("--integrators", action="store_true",
                   help="also run the paper's run with every integration method (about a minute more)")
    p.set_defaults(func=run)


def run(a) -> int:
    from ..experiments.bench import run
    from ..progress import Progress

    with Progress("bench", enabled=False if getattr(a, "quiet", False) else None) as progress:
        run(a.repeat, sim=not a.no_sim, progress=progress, integrators=a.integrators, e2e=not a.no_e2e)
    return 0
