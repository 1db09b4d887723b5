"""The ``rac bench`` command."""

from __future__ import annotations

from ._args import positive_int


def add_parser(sub) -> None:
    p = sub.add_parser("bench", help="time the controller step and the paper run")
    p.add_argument("--repeat", type=positive_int, default=2000, help="calls per timing batch")
    p.add_argument("--no-sim", action="store_true")
    p.set_defaults(func=run)


def run(a) -> int:
    from ..bench import run
    from ..progress import Progress

    with Progress("bench", enabled=False if getattr(a, "quiet", False) else None) as progress:
        run(a.repeat, sim=not a.no_sim, progress=progress)
    return 0
