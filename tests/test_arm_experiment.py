import json
from dataclasses import replace

import numpy as np
import pytest
from helpers import load_script
from pages import si_value, table, value_after

from rac.cli import main
from rac.errors import NotRedundantError
from rac.experiments.arm import ArmConfig, ExperimentConfigError, arm_metrics, run_arm
from rac.experiments.paper import adaptive_metrics
from rac.sim import SimulationResult
from rac.task import objectives, trajectories


def _rms_last(res, window):
    en = np.linalg.norm(res.e, axis=1)
    return float(np.sqrt(np.mean(en[res.t >= res.t[-1] - window] ** 2)))


def test_known_arm_defaults():
    cfg = ArmConfig("panda").resolved()
    assert cfg.frame == "panda_hand_tcp" and cfg.locked_joints == ("panda_finger_joint1", "panda_finger_joint2")
    assert len(cfg.q0) == 7
    assert ArmConfig("panda", locked_joints=()).resolved().locked_joints == ()
    rpr = ArmConfig("rpr").resolved()  # the paper's arm, task, circle and q(0) (section 6.2)
    assert (rpr.frame, rpr.task, rpr.q0, rpr.radius, rpr.period, rpr.center, rpr.objective) == (
        "ee", "planar", (0.7, 0.3, -0.7), 0.2, 5.0, (0.63, 0.19), "paper")
    with pytest.raises(ExperimentConfigError, match="give the controlled frame"):
        ArmConfig("my_arm").resolved()
    with pytest.raises(ExperimentConfigError, match="circle, line, minjerk"):
        ArmConfig("panda", path="spiral")
    with pytest.raises(ExperimentConfigError, match="plant='mujoco'"):
        ArmConfig("panda", friction=0.1)
    with pytest.raises(ExperimentConfigError, match="sampled loop"):
        ArmConfig("panda", torque_rate_limit=1000.0)


def test_pose_on_ur5_is_refused_as_not_redundant(capsys):
    """6-D pose on a 6-joint arm: m = n, no null space; refused by the library and the CLI."""
    with pytest.raises(NotRedundantError, match="not redundant"):
        run_arm(ArmConfig("ur5", task="pose"))
    assert main(["simulate", "ur5", "--task", "pose"]) == 2
    err = capsys.readouterr().err
    assert "not redundant" in err and "m = 6" in err and "n = 6" in err


@pytest.mark.slow
def test_mujoco_payload_setup_beats_non_adaptive():
    """A shortened benchmark set-up (3 s instead of 10): Panda at 1 kHz on MuJoCo with armature,
    damping, friction and an unknown 1 kg payload. The adaptive law from the nominal θ̂(0) stays
    stable and its RMS error over the last second is under a fifth of the non-adaptive one; so is the
    implicit update's from θ̂(0) = 0 without a cap on w_t."""
    base = ArmConfig("panda", plant="mujoco", rate=1000.0, payload=1.0, armature=0.1, damping=0.5, friction=0.05,
                     duration=3.0, theta_scale=1.0)
    fixed = run_arm(replace(base, adapt=False))
    adaptive = run_arm(base)
    assert fixed.failure is None and adaptive.failure is None
    assert adaptive.result.info["complete"]
    e_fixed, e_adapt = _rms_last(fixed.result, 1.0), _rms_last(adaptive.result, 1.0)
    assert e_fixed > 1e-3  # the payload matters: over a millimetre without adaptation
    assert e_adapt < 0.2 * e_fixed
    th = np.linalg.norm(adaptive.result.theta_hat, axis=1)
    assert th.max() < 2 * th[0]  # θ̂ bounded
    # the implicit update, from θ̂(0) = 0 and with the paper's w_t uncapped, as well
    implicit = run_arm(replace(base, theta_scale=0.0, update="implicit"))
    assert implicit.failure is None and implicit.extras["w_max"] is None
    assert _rms_last(implicit.result, 1.0) < 0.2 * e_fixed


def test_cli_is_the_experiment(tmp_path):
    """`rac simulate` writes run.npz and metrics.json with the reproduce block's keys, limits and
    config, and its numbers are those of run_arm with the same config."""
    out = tmp_path / "run"
    assert main(["simulate", "panda", "--rate", "1000", "--duration", "0.3", "--payload", "0.5",
                 "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    block = doc["experiments"]["arm"]
    res = SimulationResult.load(out / "run.npz")
    rpr_only = {"r1_final", "q_final_paper"}
    paper_keys = (set(_paper_block_keys()) | {"limit_excursions"}) - rpr_only
    assert paper_keys <= set(block) and "limits" in block
    assert doc["config"]["robot"] == "panda" and doc["config"]["rate"] == 1000.0 and doc["config"]["payload"] == 0.5
    direct = run_arm(ArmConfig("panda", rate=1000.0, duration=0.3, payload=0.5, theta_scale=0.8))
    np.testing.assert_array_equal(res.q, direct.result.q)
    assert block["e_rms_last_5s"] == direct.metrics["e_rms_last_5s"]
    assert block["limits"]["position"]["fraction"] == res.limits["position"]["fraction"]


def _paper_block_keys():
    """The keys of `rac reproduce`'s adaptive block, from a tiny fake RPR run."""
    N = 3
    res = SimulationResult(t=np.arange(N) * 1.0, q=np.zeros((N, 3)), qd=np.zeros((N, 3)), tau=np.zeros((N, 3)),
                           theta_hat=np.zeros((N, 5)), x=np.zeros((N, 2)), x_d=np.zeros((N, 2)), e=np.zeros((N, 2)),
                           signals={"V": np.zeros(N)})
    return adaptive_metrics(res).keys()


def test_diverged_run_keeps_its_partial_result(tmp_path, capsys):
    """K_r = 5000 M(q0) at 1 kHz is unstable (dt λ(M⁻¹K_r) = 5 > 2): the CLI says so, exits 3
    and still writes the partial run and its metrics."""
    out = tmp_path / "bad"
    assert main(["simulate", "panda", "--rate", "1000", "--kr", "5000", "--duration", "2", "--out", str(out)]) == 3
    err = capsys.readouterr().err
    assert "diverged" in err and f"wrote what it computed to {out}" in err
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["complete"] is False and "diverged" in doc["reason"]
    block = doc["experiments"]["arm"]
    assert block["diverged"]["t"] < 2.0
    res = SimulationResult.load(out / "run.npz")
    assert 1 < len(res) and res.info["complete"] is False


def test_minimum_jerk_path_reaches_its_goal():
    run = run_arm(ArmConfig("panda", path="minjerk", displacement=(0.0, 0.1, -0.05), move_time=1.0, duration=1.5,
                            theta_scale=1.0))
    res = run.result
    np.testing.assert_allclose(res.x[-1] - res.x[0], [0.0, 0.1, -0.05], atol=1e-4)
    assert np.linalg.norm(res.e[-1]) < 1e-4


def test_arm_metrics_of_a_pose_run_split_position_and_rotation():
    run = run_arm(ArmConfig("panda", task="pose", duration=0.5, rate=1000.0, theta_scale=1.0))
    m = arm_metrics(run.result)
    e = run.result.e[run.result.t >= run.result.t[-1] - 5.0]
    assert m["e_position_rms_last_5s"] == pytest.approx(np.sqrt(np.mean(np.sum(e[:, :3] ** 2, axis=1))))
    assert m["e_rms_last_5s"] ** 2 == pytest.approx(m["e_position_rms_last_5s"] ** 2 + m["e_rotation_rms_last_5s"] ** 2)
    assert m["e_position_rms_last_5s"] < 1e-3 and m["e_rotation_rms_last_5s"] < 1e-2


def _controller_accepts(name):
    import inspect

    from rac.controllers import AdaptiveController

    return name in inspect.signature(AdaptiveController).parameters


@pytest.mark.parametrize("field,value,available,name", [
    ("objective", "joint-limits", lambda: hasattr(objectives, "JointLimits"), "JointLimits"),
    ("objective", "manipulability", lambda: hasattr(objectives, "Manipulability"), "Manipulability"),
    ("path", "line", lambda: hasattr(trajectories, "Line"), "Line"),
    ("update", "implicit", lambda: _controller_accepts("update"), "update"),
    ("singular", "damped", lambda: _controller_accepts("damping"), "damp"),
])
def test_choices_that_need_newer_parts(field, value, available, name):
    """Where this rac has the part, the choice runs; where not, the error names what is missing."""
    cfg = ArmConfig("panda", duration=0.2, rate=1000.0, **{field: value})
    if not available():
        with pytest.raises(ExperimentConfigError, match=name):
            run_arm(cfg)
    else:
        run = run_arm(cfg)
        assert run.failure is None and np.linalg.norm(run.result.e, axis=1).max() < 5e-3


def test_example_own_urdf_runs_alike_on_both_plants():
    """scripts/own_urdf.py: a generated URDF file, loaded by path, tracked on both plants; MuJoCo's
    compile of the file gives the same run as Pinocchio's (both RK4 at the same sub-steps)."""
    pytest.importorskip("mujoco")
    rows = load_script("own_urdf").run(verbose=False)
    assert rows["pinocchio"]["e_max"] < 2e-3
    assert rows["mujoco"]["e_rms_last_5s"] == pytest.approx(rows["pinocchio"]["e_rms_last_5s"], rel=1e-6)


def test_example_ur5_reaches_its_goal():
    out = load_script("ur5_example").run(duration=3.0, verbose=False)
    np.testing.assert_allclose(out["moved"], [0.0, 0.15, 0.1], atol=1e-3)
    assert not out["diverged"] and out["e_final"] < 1e-3


@pytest.mark.slow
def test_example_panda_mujoco_payload():
    rows = load_script("panda_mujoco_payload").run(duration=3.0, verbose=False)
    assert not rows["adaptive"]["diverged"]
    assert rows["adaptive"]["e_rms_last_2s"] < 0.25 * rows["fixed"]["e_rms_last_2s"]


def _benchmark(controller: str) -> str:
    """A cell of docs/real-arms.md's Panda/MuJoCo benchmark table (RMS |e| over the last 5 s)."""
    return table("real-arms", "controller", "RMS |e|").cell(controller, "RMS |e|")


@pytest.mark.slow
def test_published_benchmark_figures():
    """docs/real-arms.md's Panda/MuJoCo benchmark table (scripts/tools/panda_mujoco_benchmark.py), each
    figure read from its cell and pinned to ± 2 units of the last digit printed there (± 0.1 µm
    for the µm figures)."""
    bench = load_script("panda_mujoco_benchmark")
    rows = bench.cases(bench.BASE)
    runs = {name: run_arm(cfg) for name, cfg in rows.items()}
    e = {name: r.metrics["e_rms_last_5s"] for name, r in runs.items()}
    assert all(r.failure is None for r in runs.values())
    capped = table("real-arms", "controller", "RMS |e|").row("adaptive from the nominal θ̂(0), w_t capped")
    nominal, zero = "adaptive from the nominal θ̂(0)", "adaptive from θ̂(0) = 0"
    for name, row, tol in (("non-adaptive", "non-adaptive", 0.02e-3),
                           ("adaptive, nominal theta_hat(0), safe_w_max cap", f"{nominal}, w_t capped", 0.002e-3),
                           ("adaptive, theta_hat(0) = 0, safe_w_max cap", f"{zero}, w_t capped", 0.02e-3),
                           ("adaptive, nominal theta_hat(0), implicit update", f"{nominal}, implicit", 0.1e-6),
                           ("adaptive, theta_hat(0) = 0, implicit update", f"{zero}, implicit", 0.1e-6)):
        assert e[name] == pytest.approx(si_value(_benchmark(row)), abs=tol), name
    assert runs["adaptive, theta_hat(0) = 0, implicit update"].extras["w_max"] is None  # no cap
    assert runs["non-adaptive"].extras["w_max"] == pytest.approx(value_after(capped["controller"], "safe_w_max ="),
                                                                   abs=0.005)


def test_known_arm_start_configurations_are_well_conditioned():
    """The defaults' q0 are inside the joint limits, and σ_min of the position Jacobian there is
    as the docstring of KNOWN_ARMS says."""
    from rac.experiments.arm import KNOWN_ARMS
    from rac.robot import load_robot
    from rac.task.tasks import Position

    expected = {"panda": 0.28, "ur5": 0.28, "kinova": 0.19}
    for name, d in KNOWN_ARMS.items():
        if name == "rpr":  # the paper's planar arm and start (its own tests: tests/test_section6*.py)
            continue
        robot = load_robot(name, locked_joints=d.locked_joints)
        q0 = np.array(d.q0)
        assert ((q0 > robot.lower_limits) & (q0 < robot.upper_limits)).all()
        J = Position(robot, d.frame).evaluate(q0, np.zeros(robot.nq)).J
        assert np.linalg.svd(J, compute_uv=False).min() == pytest.approx(expected[name], abs=0.005)


@pytest.mark.slow
def test_rac_simulate_panda_alone(capsys):
    """`rac simulate panda` with no options: one lap from θ̂(0) = 0.8 θ_URDF, tracked to within a
    millimetre after the start-up transient, inside all limits."""
    assert main(["simulate", "panda"]) == 0
    out = capsys.readouterr().out
    assert "position task at panda_hand_tcp, n = 7" in out and "circle path" in out
    assert "outside position limits: none" in out
    # the run lasts 4 s (ArmConfig's default), so the RMS is over all of it, and the line says so
    rms = float(out.split("RMS over the last 4 s ")[1].split(";")[0])
    assert rms < 1e-3
