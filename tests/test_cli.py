import numpy as np

from rac.cli import main
from rac.sim import SimulationResult


def test_simulate_any_arm(tmp_path, capsys):
    """`rac simulate` runs the adaptive law on an example-robot-data arm with a heavier hand."""
    out = tmp_path / "panda"
    assert main(["simulate", "panda", "--lock", "panda_finger_joint1", "panda_finger_joint2", "--frame",
                 "panda_hand_tcp", "--q0", "0", "-0.3", "0", "-2.2", "0", "2.0", "0.8", "--payload", "0.5",
                 "--duration", "1.5", "--out", str(out)]) == 0
    assert "43 base parameters" in capsys.readouterr().out
    res = SimulationResult.load(out / "run.npz")
    assert np.linalg.norm(res.e[-1]) < 1e-4
    assert np.diff(res.V).max() <= 1e-7 * res.V[0]


def test_simulate_law_options_reach_the_law():
    """--law-k-p/--law-k-c/--law-stack/--law-filter-order set the concurrent law's gains (not ignored)."""
    from rac.cli import simulate
    from rac.cli.main import build_parser
    from rac.controllers.update_laws import ConcurrentLaw
    from rac.experiments.arm import build

    a = build_parser("simulate").parse_args(["simulate", "rpr", "--law", "concurrent", "--law-k-p", "3",
                                             "--law-k-c", "40", "--law-stack", "7", "--law-filter-order", "2"])
    cfg = simulate._config(a).resolved()
    assert (cfg.law_k_p, cfg.law_k_c, cfg.law_stack, cfg.law_filter_order) == (3.0, 40.0, 7, 2)
    law = build(cfg)[0].law
    assert isinstance(law, ConcurrentLaw)
    assert (law.k_p, law.k_c, law.stack_size, law.filter_order) == (3.0, 40.0, 7, 2)
    plain = simulate._config(build_parser("simulate").parse_args(["simulate", "rpr"]))
    assert (plain.law_k_p, plain.law_k_c, plain.law_stack, plain.law_filter_order) == (1.0, 1.0, 30, 1)


def test_simulate_reports_bad_frame(capsys):
    assert main(["simulate", "rpr", "--frame", "tip", "--task", "planar"]) == 2
    assert "no frame 'tip'" in capsys.readouterr().err


def test_simulate_not_redundant(capsys):
    assert main(["simulate", "rpr", "--frame", "ee", "--task", "position"]) == 2
    assert "not redundant" in capsys.readouterr().err


def test_info(capsys):
    assert main(["info", "rpr", "--assume-zero"]) == 0
    out = capsys.readouterr().out
    assert "base parameters: 5 of 30" in out and "phi1" in out
