"""rac.hw.command: the start ramp, libfranka's low-pass and its torque-rate limit, against their formulas
(no robot needed; tests/test_franka.py drives franka-sim)."""

import math

import numpy as np
import pytest

from rac.errors import LimitError
from rac.hw.command import FRANKA_TORQUE_RATE, CommandShaper


def test_ramp_is_a_half_cosine_from_zero_to_one():
    s = CommandShaper(2, ramp_time=0.5, rate=None)
    assert s.ramp(0.0) == 0.0 and s.ramp(0.5) == 1.0 and s.ramp(3.0) == 1.0
    assert s.ramp(0.25) == pytest.approx(0.5)
    ts = np.linspace(0, 0.5, 101)
    vals = np.array([s.ramp(t) for t in ts])
    assert np.all(np.diff(vals) >= 0)
    # its slope at the ends is zero (no step in the torque rate at engagement): finite differences
    assert (s.ramp(1e-4) - s.ramp(0.0)) / 1e-4 < 1e-2
    assert s.shape(0.1, np.array([2.0, -4.0])) == pytest.approx(s.ramp(0.1) * np.array([2.0, -4.0]))


def test_lowpass_step_response_is_libfrankas_first_order_filter():
    """y_k = 1 - (1 - a)^(k+1) for a unit step from rest, a = T / (T + 1/(2π f_c))."""
    f, T = 50.0, 1e-3
    s = CommandShaper(1, ramp_time=1e-9, rate=None, cutoff=f, period=T)
    a = T / (T + 1 / (2 * math.pi * f))
    ys = [s.shape(1.0, np.ones(1))[0] for _ in range(20)]
    np.testing.assert_allclose(ys, 1 - (1 - a) ** np.arange(1, 21), rtol=1e-12)


def test_rate_limit_keeps_every_increment_inside_libfrankas_1000_nm_per_s():
    s = CommandShaper(3, ramp_time=1e-9, rate=FRANKA_TORQUE_RATE)
    step = np.array([10.0, -3.0, 0.2])
    out = np.array([s.shape(1.0, step) for _ in range(15)])
    inc = np.abs(np.diff(np.vstack([np.zeros(3), out]), axis=0))
    assert inc.max() <= (1000.0 - 1e-3) * 1e-3 + 1e-12  # 999.999 N m/s x 1 ms
    np.testing.assert_allclose(out[-1], step)  # reached after ceil(10 / 0.999999) = 11 cycles
    assert np.all(out[:10, 0] < 10.0) and out[10, 0] == pytest.approx(10.0)
    assert s.last_rate_limited.sum() == 0


def test_bad_settings_are_refused():
    with pytest.raises(LimitError, match="ramp_time"):
        CommandShaper(7, ramp_time=0.0)
    with pytest.raises(LimitError, match="cutoff"):
        CommandShaper(7, cutoff=-1.0)
    with pytest.raises(LimitError, match="torque-rate"):
        CommandShaper(7, rate=0.0)
