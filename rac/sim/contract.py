"""The contract boundary of the drivers: what a Controller and a Plant return, checked once per run.

:func:`check_first` is the one check the drivers call, on the first sample of a run (the first
output of the controller, the first value the plant returns): every field of the
:class:`~rac.controllers.ControllerOutput` (:func:`rac.controllers.base.check_fields`) and the
plant's acceleration (n,) or advanced state ((n,), (n,)). A wrong type or shape is a
:class:`~rac.errors.ShapeError` naming the class, the method, the field and the expected shape,
instead of an error deep in numpy or Pinocchio. (Every wrapped ``evaluate`` also tests τ and θ̂̇
on each call, cheaply, so a user's torque loop gets the same error.)
"""

from __future__ import annotations

import numpy as np

from ..controllers.base import _describe, check_fields
from ..errors import ShapeError


def check_first(controller, out=None, where: str = "output", plant=None, method: str | None = None,
                value=None) -> None:
    """ShapeError unless the controller's ``out`` (from ``where``) and the plant's ``value`` (from
    ``method``: ``"acceleration"`` -> q̈ (n,), ``"advance"`` -> (q, q̇)) keep their contracts."""
    if out is not None:
        check_fields(controller, out, where)
    if plant is None:
        return
    n = controller.n
    name = f"{type(plant).__name__}.{method}"
    if method == "advance":
        if not (isinstance(value, tuple) and len(value) == 2):
            raise ShapeError(f"{name} returned {_describe(value)}; expected a tuple (q, qd) of float arrays ({n},)")
        parts = zip(("q", "qd"), value)
    else:
        parts = (("qdd", value),)
    for field_name, v in parts:
        if not (isinstance(v, np.ndarray) and v.shape == (n,) and v.dtype.kind == "f"):
            raise ShapeError(f"{name} returned {field_name} as {_describe(v)}; expected a float numpy array of "
                             f"shape ({n},)")
