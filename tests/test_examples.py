"""The copyable examples in scripts/ do what they say."""

import numpy as np
from helpers import load_script


def test_panda_1khz_loop_tracks_with_a_heavier_hand():
    out = load_script("panda_loop").run(duration=2.0, verbose=False)
    assert np.isfinite(out["w_max"]) and out["w_max"] > 1.0
    assert out["e_max_last_1s"] < 5e-4  # 0.5 mm, with a 0.5 kg payload and friction the model lacks
    assert out["e_max"] < 1e-2
