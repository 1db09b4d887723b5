"""The copyable examples in scripts/ do what they say."""

import importlib.util
from pathlib import Path

import numpy as np

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_panda_1khz_loop_tracks_with_a_heavier_hand():
    out = _load("panda_loop").run(duration=2.0, verbose=False)
    assert np.isfinite(out["w_max"]) and out["w_max"] > 1.0
    assert out["e_max_last_1s"] < 5e-4  # 0.5 mm, with a 0.5 kg payload and friction the model lacks
    assert out["e_max"] < 1e-2
