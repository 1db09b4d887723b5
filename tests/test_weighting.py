import numpy as np
import pytest

from rac.controllers.weighting import Constant, Exponential, PaperWeighting, Power, Saturated, safe_w_max


@pytest.mark.parametrize("w", [Constant(2.0), Power(0.3), Exponential(0.5), PaperWeighting(),
                               PaperWeighting(b=3.0, c=1.5), Saturated(PaperWeighting(), 100.0)])
def test_ratio_is_derivative(w):
    eps = 1e-6
    for t in (0.0 + 2 * eps, 0.3, 1.0, 4.0, 9.0):
        fd = (w.value(t + eps) - w.value(t - eps)) / (2 * eps)
        assert w.derivative(t) == pytest.approx(fd, rel=1e-6, abs=1e-6)


def test_paper_weighting_values():
    w = PaperWeighting()
    assert w.value(0.0) == pytest.approx(1 / 0.12)
    assert 650 < w.value(10.0) < 750  # "w_t grows to about 700 by t = 10 s"
    assert all(w.ratio(t) > 0 for t in np.linspace(0, 20, 50))


def test_saturation():
    w = Saturated(PaperWeighting(), 50.0)
    assert w.value(20.0) == 50.0 and w.ratio(20.0) == 0.0
    assert w.value(0.0) == PaperWeighting().value(0.0)


def test_invalid_weightings():
    with pytest.raises(ValueError):
        Power(0.0)
    with pytest.raises(ValueError):
        Exponential(-1.0)
    with pytest.raises(ValueError):
        Saturated(Constant(), 0.0)


def test_safe_w_max_scales_with_period():
    Y = np.array([[1.0, 2.0], [0.5, -1.0]])
    D = np.diag([0.5, 2.0])
    w1 = safe_w_max(1e-3, Y, np.eye(2), D)
    assert safe_w_max(1e-4, Y, np.eye(2), D) == pytest.approx(10 * w1)
    lam = np.linalg.eigvalsh(Y @ Y.T)[-1]
    assert w1 == pytest.approx(0.5 / (1e-3 * np.sqrt(lam / 0.5)))
