import math

import numpy as np
import pytest

from fmu_common import ParameterError, PhysicalPlate, PlateParameters, check_mode


def test_defaults_are_the_papers_simulation_set():
    p = PlateParameters()
    assert (p.eps, p.mu1, p.mu2, p.a, p.theta, p.xi, p.L) == (3.0, 1.8, 0.2, 0.2, 0.057, 0.2, 9.0)
    assert p.speeds == pytest.approx((1 / math.sqrt(3), 1 / math.sqrt(1.8), 1 / math.sqrt(0.2)), rel=1e-15)
    assert p.kGh == pytest.approx(0.2 / 3, rel=1e-15)


def test_table2_maps_to_the_dimensionless_set_but_xi_is_58():
    messages = []
    p = PlateParameters.from_physical(report=messages.append)
    assert p.eps == pytest.approx(3.0, rel=1e-3)
    assert p.mu1 == pytest.approx(1.8, rel=1e-12)
    assert p.mu2 == pytest.approx(0.2, rel=1e-12)
    assert p.a == pytest.approx(0.2, rel=1e-12)
    assert p.theta == pytest.approx(0.0571, rel=2e-3)
    assert p.xi == pytest.approx(58.2, rel=2e-3)  # not the 0.2 the paper simulates (docs/model.md, section 2.2)
    assert p.L == 9.0
    assert len(messages) == 1 and "xi=58.2" in messages[0]
    assert "too large" in messages[0]  # exp(sqrt(eps) c1bar) ~ 4e12 at x = 1
    assert p.riemann_weight_max == pytest.approx(math.exp(math.sqrt(p.eps) * p.c1bar), rel=1e-14)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(eps=0.0), "eps = 0.0 must be > 0"),
        (dict(a=-1.0), "a = -1.0 must be > 0"),
        (dict(L=float("inf")), "L = inf must be finite"),
        (dict(mu1=float("nan")), "mu1 = nan must be finite"),
        (dict(theta=-0.1), "theta = -0.1 must be >= 0"),
        (dict(xi="fast"), "xi = 'fast' is not a number"),
        (dict(mu1=3.0), "equal wave speeds"),
        (dict(mu1=4.0), "ordering violated"),
        (dict(mu2=2.0), "ordering violated"),
    ],
)
def test_bad_parameters_are_refused_with_the_rule(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        PlateParameters(**kwargs)


def test_replace_validates_and_rejects_unknown_names():
    p = PlateParameters().replace(theta=0.0, xi=0.0)
    assert (p.theta, p.xi) == (0.0, 0.0)
    with pytest.raises(ParameterError, match="unknown"):
        PlateParameters().replace(zeta=1.0)
    with pytest.raises(ParameterError, match="eps"):
        PlateParameters().replace(eps=-3.0)


@pytest.mark.parametrize("bad", [-1, 1.5, 2.0, "3", True, None])
def test_mode_index_must_be_a_non_negative_integer(bad):
    with pytest.raises(ParameterError, match="mode n"):
        check_mode(bad)


def test_mode_index_accepts_numpy_integers():
    assert check_mode(np.int64(3)) == 3
    assert PlateParameters().wavenumber(np.int32(2)) == pytest.approx(2 * math.pi / 9.0, rel=1e-15)


def test_physical_values_must_be_positive():
    with pytest.raises(ParameterError, match="U = -1.0 must be > 0"):
        PhysicalPlate(U=-1.0)
