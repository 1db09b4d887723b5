"""Peaks the 1 ms output grid hides (issue 19): Niemeyer–Slotine with the printed λ_s = 50 peaks between two
samples; rac.experiments.peaks resolves it, and τ(0) = K_D q̇_r(0) does not depend on P."""

import numpy as np
import pytest

import rac
from rac.experiments.paper import PaperConfig
from rac.experiments.peaks import torque_peak
from rac.experiments.section6 import run_specs


@pytest.mark.parametrize("key", ["ns_p5_printed", "ns_p200_printed"])
def test_printed_gain_peak_is_resolved_not_read_off_the_grid(key):
    cfg = PaperConfig()
    spec = run_specs(cfg)[key]
    ctrl, plant, q0 = spec.build()
    res = rac.simulate(ctrl, plant, q0, duration=0.005, output_period=1e-3, method="DOP853", rtol=cfg.rtol,
                       atol=cfg.atol)
    pk = torque_peak(spec.build, res, "DOP853", cfg.rtol, cfg.atol, 1e-3)
    # an independent, finer look at the peak (0.1 µs around where it is) agrees to 0.05 %
    ctrl2, plant2, _ = spec.build()
    fine = rac.simulate(ctrl2, plant2, q0, duration=2 * pk["t"], output_period=1e-7, method="DOP853",
                        rtol=1e-9, atol=cfg.atol * 1e-2)
    assert pk["value"] == pytest.approx(np.abs(fine.tau).max(), rel=5e-4)
    assert 0 < pk["t"] < 1e-3  # between the first two samples of the grid
    assert pk["value"] > 3 * pk["output_grid_max"]  # the grid misses most of it
    # τ(0) = K_D q̇_r(0) (q̇(0) = 0, â(0) = 0): the same for every P, and below the peak
    out = ctrl.evaluate(0.0, q0, np.zeros(3), ctrl.theta_hat0)
    assert pk["tau0"] == pytest.approx(np.abs(out.tau).max(), rel=1e-12)
    assert pk["tau0"] == pytest.approx(2109.29, rel=1e-4) and pk["value"] > 8 * pk["tau0"]
    assert "dense output every 0.5 µs" in pk["how"]
