"""Option types for the commands: each checks its value when the command line is parsed,
so a bad option is a one-line usage error before any work starts."""

from __future__ import annotations

import argparse
import math

from .. import _checks as chk
from ..errors import RacError


def _wrap(check):
    def parse(text: str):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
        try:
            return check(value)
        except RacError as exc:
            raise argparse.ArgumentTypeError(str(exc).replace("value must", "must", 1)) from None
    parse.__name__ = check.__name__
    return parse


positive_float = _wrap(lambda v: chk.positive(v, "value"))
nonnegative_float = _wrap(lambda v: chk.nonnegative(v, "value"))
finite_float = _wrap(lambda v: chk.finite(v, "value"))


def _nonzero(v: float) -> float:
    if not (math.isfinite(v) and v != 0):
        raise chk.bad("value", v, "a finite non-zero number")
    return v


nonzero_float = _wrap(_nonzero)
fraction = _wrap(lambda v: chk.in_range(v, "value", 0.0, 1.0, hi_open=True))


def positive_int(text: str) -> int:
    try:
        return chk.integer(int(text), "value", 1)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None
