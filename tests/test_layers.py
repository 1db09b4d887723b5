"""The package layout is the architecture: import-linter's contracts in pyproject.toml
(layers in order, no cycles, the native core a leaf imported only by its backends) hold."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_import_contracts_hold():
    exe = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    if not Path(exe).exists():
        pytest.fail("lint-imports is missing: pip install -e '.[dev]' installs import-linter")
    r = subprocess.run([exe], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]


def test_every_package_says_what_it_holds_and_may_import():
    """Each layer's __init__ docstring states what it holds and what it may import."""
    import importlib

    for name in ("rac.robot", "rac.task", "rac.analysis", "rac.controllers", "rac.sim", "rac.viz",
                 "rac.experiments", "rac.cli"):
        doc = importlib.import_module(name).__doc__ or ""
        assert len(doc) > 80, f"{name} has no docstring saying what it holds"
        assert "import" in doc, f"{name}'s docstring does not say what it may import"
