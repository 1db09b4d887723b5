"""Experiment files (rac.experiments.files, rac run): load, write, rerun exactly, one-line errors."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

import rac.experiments as E
from rac.cli import main
from rac.experiments import files
from rac.experiments.arm import ArmConfig, ExperimentConfigError, controller_laws

ROOT = Path(__file__).resolve().parents[1]
RPR = """\
# a short RPR run
duration = 0.2
rate = 1000.0

[robot]
name = "rpr"
frame = "ee"
q0 = [0.0, 1.2, 0.4]

[task]
kind = "planar"

[controller]
K_r_scale = 80.0
theta_scale = 0.5
"""


def test_example_loads_into_a_frozen_armconfig():
    cfg = E.load(ROOT / "examples" / "panda_mujoco.toml")
    assert isinstance(cfg, ArmConfig)
    assert (cfg.robot, cfg.plant, cfg.rate, cfg.law) == ("panda", "mujoco", 1000.0, "gradient")
    assert cfg.payload > 0 and cfg.duration <= 2.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.payload = 1.0
    assert dataclasses.replace(cfg, payload=1.5).payload == 1.5


def test_every_field_is_a_key_and_the_writer_round_trips():
    """Each ArmConfig field has one file key; parse(dumps(cfg)) == cfg for values that are not
    short decimals (repr must carry every bit), inf, None and tuples."""
    assert sorted(k.field for k in files.SCHEMA) == sorted(f.name for f in dataclasses.fields(ArmConfig))
    cfg = ArmConfig("rpr", frame="ee", q0=(0.1 + 0.2, 1.0 / 3.0, -2e-17), task="planar", kr=100.0 / 7.0,
                    w_max=None, rate=None, theta_bar=math.inf, torque_rate_limit=None, locked_joints=(),
                    displacement=(0.05, -0.1), seed=12, method="RK45", rtol=1e-9)
    back = files.parse(files.dumps(cfg))
    assert back == cfg
    assert back.q0[0] == 0.1 + 0.2  # the bits, not the decimal


def _error(text: str, tmp_path: Path) -> str:
    p = tmp_path / "exp.toml"
    p.write_text(text)
    with pytest.raises(ExperimentConfigError) as info:
        files.load(p)
    msg = str(info.value)
    assert "\n" not in msg
    return msg


def _line(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


@pytest.mark.parametrize("change, key, what", [
    ("K_r_scale = 80.0", "controller.K_r_scale", "must be > 0"),
    ("theta_scale = 0.5", "controller.theta_scale", "must be a number"),
    ("frame = \"ee\"", "robot.frame", "unknown key"),
    ("kind = \"planar\"", "task.kind", "must be one of"),
])
def test_errors_name_the_file_line_and_key(tmp_path, change, key, what):
    bad = {"controller.K_r_scale": "K_r_scale = -80.0", "controller.theta_scale": "theta_scale = \"half\"",
           "robot.frame": "fram = \"ee\"", "task.kind": "kind = \"elbow\""}[key]
    text = RPR.replace(change, bad)
    msg = _error(text, tmp_path)
    shown = key if key != "robot.frame" else "robot.fram"
    assert msg.startswith(f"{tmp_path / 'exp.toml'}:{_line(text, bad)}: {shown}: "), msg
    assert what in msg


def test_values_impossible_together_name_a_key_and_line(tmp_path):
    text = RPR + "\n[noise]\nq_std = 0.01\n"
    msg = _error(text.replace("rate = 1000.0", "rate = \"none\""), tmp_path)
    assert ":" in msg and "noise.q_std" in msg and "sampled loop" in msg
    text = RPR + "\n[plant]\nkind = \"pinocchio\"\nfriction = 0.1\n"
    msg = _error(text, tmp_path)
    assert msg.startswith(f"{tmp_path / 'exp.toml'}:{_line(text, 'friction')}: plant.friction"), msg
    assert "not valid TOML" in _error("duration = = 1", tmp_path)


def test_law_is_checked_against_what_the_controller_offers(tmp_path):
    laws = controller_laws()
    assert "gradient" in laws
    for law in ("gradient", "composite", "concurrent", "consistent"):
        text = RPR.replace("K_r_scale = 80.0", f"K_r_scale = 80.0\nlaw = \"{law}\"")
        if law in laws:
            (tmp_path / "ok.toml").write_text(text)
            assert files.load(tmp_path / "ok.toml").law == law
        else:
            msg = _error(text, tmp_path)
            assert f"controller.law = {law!r}" in msg and "gradient" in msg


def test_rac_run_writes_the_resolved_experiment_which_reruns_exactly(tmp_path):
    exp = tmp_path / "rpr.toml"
    exp.write_text(RPR)
    assert main(["run", str(exp), "--out", str(tmp_path / "a"), "--quiet"]) == 0
    resolved = tmp_path / "a" / "experiment.toml"
    assert files.load(resolved) == files.load(exp).resolved()
    assert "locked_joints = []" in resolved.read_text()  # every default written out
    assert main(["run", str(resolved), "--out", str(tmp_path / "b"), "--quiet"]) == 0
    ma, mb = (json.loads((tmp_path / d / "metrics.json").read_text()) for d in "ab")
    a, b = ma["experiments"]["arm"], mb["experiments"]["arm"]
    assert {k for k in a if a[k] != b[k]} <= {"wall_time_s"}
    with np.load(tmp_path / "a" / "run.npz") as za, np.load(tmp_path / "b" / "run.npz") as zb:
        for k in ("t", "q", "tau", "theta_hat"):
            np.testing.assert_array_equal(za[k], zb[k])


def test_rac_run_bad_file_is_one_line_exit_2(tmp_path, capsys):
    exp = tmp_path / "bad.toml"
    exp.write_text(RPR.replace("duration = 0.2", "duration = 0"))
    assert main(["run", str(exp)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"{exp}:2: duration: must be > 0" in err


def test_the_schema_page_is_the_schema():
    page = (ROOT / "docs" / "experiment-files.md").read_text()
    assert files.schema_markdown() in page, "docs/experiment-files.md: regenerate the key table " \
        "(python -c 'from rac.experiments.files import schema_markdown; print(schema_markdown())')"


class _Recorder:
    """A stand-in controller: records the q, q̇ its step receives."""

    def __init__(self, n):
        self.n, self.seen, self.last_output = n, [], None

    def step(self, t, q, qd, dt):
        self.seen.append((np.array(q), np.array(qd)))
        return np.zeros(self.n)


def test_measurement_noise_adds_seeded_gaussian_draws():
    from rac.controllers.noise import MeasurementNoise

    rec = _Recorder(3)
    noisy = MeasurementNoise.__new__(MeasurementNoise)  # skip the wrapper's type check for the stand-in
    noisy.inner, noisy.n, noisy.q_std, noisy.qd_std, noisy.seed = rec, 3, 0.01, 0.2, 5
    noisy.rng = np.random.default_rng(5)
    q, qd = np.array([0.1, 0.2, 0.3]), np.array([1.0, -1.0, 0.5])
    for k in range(3):
        noisy.step(k * 1e-3, q, qd, 1e-3)
    draws = np.random.default_rng(5).standard_normal((3, 2, 3))
    for (sq, sqd), d in zip(rec.seen, draws):
        np.testing.assert_allclose(sq, q + 0.01 * d[0], rtol=0, atol=1e-15)
        np.testing.assert_allclose(sqd, qd + 0.2 * d[1], rtol=0, atol=1e-15)


def test_noise_runs_are_functions_of_the_seed():
    from rac.experiments.arm import run_arm

    base = files.parse(RPR + "\n[noise]\nq_std = 1e-4\nqd_std = 1e-3\n")
    a, b = run_arm(base), run_arm(base)
    c = run_arm(dataclasses.replace(base, seed=1))
    np.testing.assert_array_equal(a.result.tau, b.result.tau)
    assert not np.array_equal(a.result.tau, c.result.tau)


def test_a_law_the_controller_adds_is_accepted(tmp_path, monkeypatch):
    """When AdaptiveController publishes more laws (another branch adds law=...), files take them."""
    from rac.controllers import AdaptiveController

    monkeypatch.setattr(AdaptiveController, "LAWS", ("gradient", "composite"), raising=False)
    (tmp_path / "c.toml").write_text(RPR.replace("K_r_scale = 80.0", "K_r_scale = 80.0\nlaw = \"composite\""))
    assert files.load(tmp_path / "c.toml").law == "composite"
    msg = _error(RPR.replace("K_r_scale = 80.0", "K_r_scale = 80.0\nlaw = \"consistent\""), tmp_path)
    assert "offers gradient, composite" in msg


@pytest.mark.slow
def test_the_shipped_example_runs_and_tracks(tmp_path):
    assert main(["run", str(ROOT / "examples" / "panda_mujoco.toml"), "--out", str(tmp_path), "--quiet"]) == 0
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["complete"] and doc["setup"]["plant"]["kind"] == "mujoco"
    assert doc["experiments"]["arm"]["e_max"] < 0.01  # a 0.1 m circle tracked within 1 cm


@pytest.mark.parametrize("value, what", [
    ("[0.0, 0.1]", "must be a list of 3 numbers"),
    ("0.05", "must be a list of numbers"),
    ("[0.0, \"a\", 0.0]", "must be a list of numbers"),
    ("[0.0, inf, 0.0]", "must be finite numbers"),
])
def test_payload_com_is_three_numbers(tmp_path, value, what):
    text = RPR + f"\n[plant]\npayload = 1.0\npayload_com = {value}\n"
    msg = _error(text, tmp_path)
    assert msg.startswith(f"{tmp_path / 'exp.toml'}:{_line(text, 'payload_com')}: plant.payload_com: "), msg
    assert what in msg


def test_payload_com_reaches_the_plant(tmp_path):
    from rac.experiments.arm import build

    p = tmp_path / "exp.toml"
    p.write_text(RPR + "\n[plant]\npayload = 1.0\npayload_com = [0.0, 0.02, 0.0]\n")
    cfg = files.load(p)
    assert cfg.payload_com == (0.0, 0.02, 0.0)
    plant = build(cfg.resolved())[1]
    inertia = plant.model.inertias[plant.model.frames[plant.robot.frame_id(cfg.resolved().frame)].parentJoint]
    base = build(dataclasses.replace(cfg, payload_com=(0.0, 0.0, 0.0)).resolved())[1]
    base_inertia = base.model.inertias[base.model.frames[base.robot.frame_id(cfg.resolved().frame)].parentJoint]
    # the same mass, its centre moved: m_total Δc = m_payload R (0, 0.02, 0)
    R = plant.model.frames[plant.robot.frame_id(cfg.resolved().frame)].placement.rotation
    assert inertia.mass == pytest.approx(base_inertia.mass)
    np.testing.assert_allclose(inertia.mass * (inertia.lever - base_inertia.lever), R @ [0.0, 0.02, 0.0], atol=1e-12)
    with pytest.raises(ExperimentConfigError, match="payload_com must be three finite numbers"):
        dataclasses.replace(cfg, payload_com=(0.0, 0.1))
