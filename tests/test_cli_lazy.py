"""What ``import rac`` and ``rac --help`` load (issue 20's lazy imports): asserted on the modules, in a
fresh interpreter, never on a clock."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from rac.cli.commands import COMMANDS

HEAVY = ("scipy", "matplotlib", "meshcat", "mujoco")


def _loaded(code: str) -> dict:
    """Run ``code`` in a fresh interpreter; the top-level packages and rac modules it loaded, and its stdout."""
    probe = (code + "\nimport sys, json\n"
             "print('\\n@@' + json.dumps(sorted({m.split('.')[0] for m in sys.modules} | "
             "{m for m in sys.modules if m.startswith('rac.')})))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    text, _, mods = out.stdout.rpartition("\n@@")
    return {"modules": set(json.loads(mods)), "stdout": text}


def test_import_rac_loads_no_heavy_library():
    mods = _loaded("import rac")["modules"]
    assert not mods & set(HEAVY + ("pinocchio", "numpy")), mods & set(HEAVY + ("pinocchio", "numpy"))


def test_the_common_names_load_no_scipy_matplotlib_meshcat_mujoco():
    """A user script's imports (controller, plants, drivers, tasks) pull Pinocchio and numpy only."""
    mods = _loaded("from rac import AdaptiveController, PinocchioPlant, simulate, simulate_sampled, load_robot, "
                   "Position, Circle, PinocchioRegressor, Quadratic, PaperWeighting")["modules"]
    assert "pinocchio" in mods
    assert not mods & set(HEAVY), mods & set(HEAVY)


def test_rac_help_imports_no_command_and_lists_every_command():
    got = _loaded("from rac.cli.main import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass")
    mods, text = got["modules"], " ".join(got["stdout"].split())
    assert not mods & set(HEAVY + ("pinocchio", "numpy")), mods & set(HEAVY + ("pinocchio", "numpy"))
    assert not {f"rac.cli.{name}" for name, _ in COMMANDS} & mods
    for name, help_ in COMMANDS:
        assert f"{name} {' '.join(help_.split())}" in text or f"{name} " in text and help_.split()[0] in text


@pytest.mark.parametrize("name", [name for name, _ in COMMANDS])
def test_a_command_imports_its_module_alone(name):
    mods = _loaded(f"from rac.cli.main import main\ntry:\n    main(['{name}', '--help'])\nexcept SystemExit:\n"
                   "    pass")["modules"]
    assert f"rac.cli.{name}" in mods
    assert not {f"rac.cli.{other}" for other, _ in COMMANDS if other != name} & mods


def test_each_command_registers_the_help_line_rac_help_lists():
    from rac.cli.main import build_parser

    parser = build_parser(None)  # every command in full
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    registered = {a.dest: a.help for a in sub._choices_actions}
    assert registered == dict(COMMANDS)


def test_subpackages_read_as_attributes_still_work_without_scipy():
    """``import rac`` then ``rac.robot.rpr`` (as the docs do): the first read loads what ``import rac``
    loaded before it was lazy, still without scipy and the other heavy libraries."""
    got = _loaded("import rac\nprint(rac.robot.rpr.from_paper([0.3, 0.7, -0.7]).tolist())\n"
                  "print(rac.sim.drivers.CHECK_BLOCK)")
    assert got["stdout"].split() == ["[0.7,", "0.3,", "-0.7]", "64"]
    assert not got["modules"] & set(HEAVY)
