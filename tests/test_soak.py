"""The 2-minute soak (scripts/soak.py --duration 120): 120 000 samples at 1 kHz of Panda with the paper's
w_t, the implicit update and σ. Memory must stay flat and θ̂ bounded; step times are printed by the
script, not asserted (a shared machine)."""

import numpy as np
import pytest
from helpers import load_script


def _soak():
    return load_script("soak")


@pytest.mark.slow
def test_two_minute_soak_memory_flat_and_theta_bounded():
    soak = _soak()
    out = soak.run(duration=120.0, window=30.0, check_timing=False, verbose=False)
    assert out["steps"] == 120_000 and len(out["windows"]) == 4
    assert out["rss_growth_mb"] <= soak.RSS_GROWTH_MB, out["windows"]
    norms = [w["theta_norm_max"] for w in out["windows"]]
    assert np.isfinite(norms).all() and max(norms) <= soak.THETA_MARGIN * out["theta_bar"], norms
    assert out["e_max_last_window"] < 1e-3  # still tracking the circle (m) after two minutes
    assert out["passed"]
