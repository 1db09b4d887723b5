"""The MuJoCo plant's default integration (one RK4 step per control period) against the accuracy
table of docs/performance.md: the page's figures are read from the page and checked on a shorter
run of the same set-up (errors only grow along a run, so the 10 s figures bound a 2 s run's)."""

from __future__ import annotations

import numpy as np
import pytest
from pages import si_value, table

pytest.importorskip("mujoco")

from rac.experiments.arm import ArmConfig, build  # noqa: E402
from rac.sim import simulate_sampled  # noqa: E402
from rac.sim.mujoco_plant import DEFAULT_INTEGRATOR, DEFAULT_SUBSTEPS, MuJoCoPlant  # noqa: E402

DURATION = 2.0


def _q(substeps=None, integrator=None):
    cfg = ArmConfig(robot="panda", rate=1000.0, duration=DURATION, plant="mujoco").resolved()
    ctrl, plant, q0, _ = build(cfg)
    ctrl.set_backend("python")
    if substeps is not None:
        plant = MuJoCoPlant(ctrl.robot, substeps=substeps, integrator=integrator)
    return simulate_sampled(ctrl, plant, q0, duration=DURATION).q, plant


def _page_error(integrator: str, substeps: int) -> float:
    t = table("performance", "integrator", "substeps", "max")
    rows = [r for r in t.rows if r[0] == integrator and r[1] == str(substeps)]
    assert len(rows) == 1, (integrator, substeps)
    return si_value(rows[0][t.column("max")])


@pytest.mark.slow
def test_the_default_is_as_accurate_as_the_page_says_and_euler_is_not():
    q_ref, _ = _q(100, "RK4")
    q_def, plant = _q()
    assert (plant.substeps, plant.integrator) == (DEFAULT_SUBSTEPS, DEFAULT_INTEGRATOR) == (1, "RK4")
    err_default = np.abs(q_def - q_ref).max()
    assert err_default <= _page_error("RK4", 1)
    q_euler, _ = _q(1, "Euler")
    err_euler = np.abs(q_euler - q_ref).max()
    # the choice's reason: Euler's error is orders of magnitude above RK4's at one step per period
    assert err_euler > 1e3 * err_default
    assert _page_error("Euler", 1) > 1e3 * _page_error("RK4", 1)


def test_an_explicit_choice_is_kept(panda):
    plant = MuJoCoPlant(panda, substeps=7, integrator="Euler")
    assert (plant.substeps, plant.integrator) == (7, "Euler")
    cfg = ArmConfig(robot="panda", rate=1000.0, duration=0.1, plant="mujoco", substeps=4).resolved()
    assert build(cfg)[1].substeps == 4


def test_mass_matrix_is_pinocchios_with_payload_and_armature(panda, rng):
    """The lean mass_matrix (kinematics, com, CRB stages only) is Pinocchio's M(q) + armature."""
    from rac.sim import PinocchioPlant

    plant = MuJoCoPlant(panda, payload_mass=1.0, payload_frame="panda_hand_tcp", armature=0.1)
    ref = PinocchioPlant(panda, payload_mass=1.0, payload_frame="panda_hand_tcp", armature=0.1)
    for _ in range(3):
        q = panda.random_configuration(rng)
        np.testing.assert_allclose(plant.mass_matrix(q), ref.mass_matrix(q), atol=1e-12)
