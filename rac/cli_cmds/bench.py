"""The ``rac bench`` command."""

from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("bench", help="time the controller step and the paper run")
    p.add_argument("--repeat", type=int, default=2000)
    p.add_argument("--no-sim", action="store_true")
    p.set_defaults(func=run)


def run(a) -> int:
    from ..bench import run

    run(a.repeat, sim=not a.no_sim)
    return 0
