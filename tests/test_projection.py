import numpy as np
import pytest

from fmu_controller.projection import StationTransform


@pytest.mark.parametrize("stations, N", [(37, 3), (37, 35), (9, 6)])
def test_projection_is_exact_for_sampled_modal_sums(stations, N):
    rng = np.random.default_rng(stations + N)
    tr = StationTransform(stations, 9.0, N)
    c_sin = rng.normal(size=(4, N + 1))
    c_sin[:, 0] = 0.0  # sin(0) carries nothing
    c_cos = rng.normal(size=(4, N + 1))
    y = np.linspace(0, 9.0, stations)
    n = np.arange(N + 1)
    f = c_sin @ np.sin(np.outer(n, np.pi * y / 9.0))
    g = c_cos @ np.cos(np.outer(n, np.pi * y / 9.0))
    np.testing.assert_allclose(tr.project_sine(f), c_sin, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.project_cosine(g), c_cos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.synthesize_sine(c_sin), f, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.synthesize_cosine(c_cos), g, rtol=0, atol=1e-12)


def test_projection_matches_continuous_coefficients():
    """The factors are the continuous ones: 2/L, and 1/L for the mean (docs/model.md, section 5)."""
    L = 9.0
    tr = StationTransform(721, L, 3)
    y = tr.y
    f = np.exp(-((y - 3.0) ** 2))  # smooth and ~0 at both ends
    yy = np.linspace(0, L, 200001)
    ff = np.exp(-((yy - 3.0) ** 2))
    for n in range(1, 4):
        exact = 2 / L * np.trapezoid(ff * np.sin(n * np.pi * yy / L), yy)
        assert tr.project_sine(f)[n] == pytest.approx(exact, abs=1e-9)
    # trapezoidal rule, O(h^2) with h = 0.0125 where f does not vanish at the ends
    assert tr.project_cosine(f)[0] == pytest.approx(np.trapezoid(ff, yy) / L, abs=1e-8)


def test_projection_refuses_unresolvable_modes():
    with pytest.raises(ValueError, match="N <= Ns - 2"):
        StationTransform(5, 9.0, 4)
    with pytest.raises(ValueError, match="stations"):
        StationTransform(2, 9.0, 0)
    with pytest.raises(ValueError, match="L ="):
        StationTransform(9, -1.0, 2)
