"""Shared test helpers (imported by test modules; fixtures stay in conftest.py)."""

from __future__ import annotations

import importlib.util
import inspect
from pathlib import Path
from types import ModuleType

import numpy as np

from rac.robot.registry import KNOWN_ROBOTS

PANDA_FINGERS = list(KNOWN_ROBOTS["panda"].locked_joints)
PANDA_Q0 = np.array(KNOWN_ROBOTS["panda"].q0)


SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"


def load_script(name: str) -> ModuleType:
    """``scripts/<name>.py`` (else ``scripts/tools/<name>.py``) loaded as a module, for its functions."""
    path = SCRIPTS / f"{name}.py"
    if not path.exists():
        path = SCRIPTS / "tools" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def rpr_config(rng):
    """A random RPR configuration away from r1 = 0 (the singular set of section 6.1)."""
    return np.array([rng.uniform(-np.pi, np.pi), rng.uniform(0.2, 1.0), rng.uniform(-np.pi, np.pi)])


def concrete_subclasses(cls) -> list:
    """Every concrete (non-abstract) subclass of ``cls`` defined so far, recursively."""
    out, todo = [], list(cls.__subclasses__())
    while todo:
        c = todo.pop()
        todo.extend(c.__subclasses__())
        if not inspect.isabstract(c) and c not in out:
            out.append(c)
    return out


def module_classes_with(module, method: str) -> list:
    """Public classes defined in ``module`` that have a callable ``method``."""
    return [obj for name, obj in vars(module).items()
            if inspect.isclass(obj) and obj.__module__ == module.__name__ and not name.startswith("_")
            and callable(getattr(obj, method, None))]


def central_difference(f, t: float, eps: float = 1e-6):
    """(f(t + eps) - f(t - eps)) / (2 eps) for array-valued f."""
    return (np.asarray(f(t + eps)) - np.asarray(f(t - eps))) / (2 * eps)
