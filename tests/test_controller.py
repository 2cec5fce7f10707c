"""The in-process controller: projection, loads, semantics of start/step, state, bad input."""
import numpy as np
import pytest

from fmu_controller.controller import MEASUREMENTS, ControllerSettings, MeasurementError, PlateControllerCore
from fmu_controller.observer import ModalObserver
from fmu_controller.observer_kernels import ObserverDesign
from fmu_controller.output_feedback import OutputFeedback
from fmu_controller.kernels import StateFeedbackDesign, feedback_gains
from fmu_controller.state_feedback import StateFeedbackLaw
from fmu_plate import ParameterError, PlateParameters

FAST = dict(N=2, stations=9, observer_nx=16, kernel_dx=0.04, delta=(2.0, 2.0, 2.0), l=(20.0, 20.0, 20.0))


@pytest.fixture(scope="module")
def core():
    return PlateControllerCore(ControllerSettings(**FAST), dt=1e-3)


def _station_values(core, rng):
    """Sampled modal sums n <= N with known coefficients, in MEASUREMENTS order."""
    N, y, L = core.settings.N, core.transform.y, core.settings.params.L
    n = np.arange(N + 1)
    c = rng.normal(size=(9, N + 1))
    c[:6, 0] = 0.0  # w, alpha: sine modes, n = 0 is absent
    sin = np.sin(np.outer(n, np.pi * y / L))
    cos = np.cos(np.outer(n, np.pi * y / L))
    meas = np.vstack([c[:6] @ sin, c[6:] @ cos])
    return c, meas


def test_modal_measurements_recover_the_modes(core):
    c, meas = _station_values(core, np.random.default_rng(1))
    Z0, X = core.modal_measurements(meas)
    p = core.settings.params
    i = {name: k for k, name in enumerate(MEASUREMENTS)}
    expect_Z0 = np.stack([c[i["w_x"]] + np.sqrt(p.eps) * c[i["w_t"]],
                          c[i["alpha_x"]] + np.sqrt(p.mu1) * c[i["alpha_t"]],
                          c[i["beta_x"]] + np.sqrt(p.mu2) * c[i["beta_t"]]], axis=1)
    expect_X = np.stack([c[i["w"]], c[i["alpha"]], c[i["beta"]]], axis=1)
    np.testing.assert_allclose(Z0, expect_Z0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(X, expect_X, rtol=0, atol=1e-12)


def test_zero_measurements_give_zero_loads(core):
    core.reset()
    zero = np.zeros((9, core.settings.stations))
    assert np.all(core.start(zero) == 0.0)
    for _ in range(5):
        assert np.all(core.step(zero) == 0.0)
    assert core.estimated_energy() == 0.0


def test_fast_step_equals_the_per_mode_output_feedback(core):
    """The stacked step reproduces OutputFeedback.initialize/step mode by mode."""
    s = core.settings
    rng = np.random.default_rng(2)
    samples = [_station_values(core, rng)[1] * 1e-2 for _ in range(6)]
    core.reset()
    loads = [core.start(samples[0])] + [core.step(m) for m in samples[1:]]
    refs = []
    for n in range(s.N + 1):
        ob = ModalObserver(s.params, n, ObserverDesign(s.l), nx=s.observer_nx, dt=1e-3,
                           kernel_nx=max(s.observer_nx, 50))
        law = StateFeedbackLaw(feedback_gains(s.params, n, StateFeedbackDesign(s.delta), dx=s.kernel_dx), ob.x)
        refs.append(OutputFeedback.from_law(ob, law))
    for k, m in enumerate(samples):
        Z0, X = core.modal_measurements(m)
        U = np.array([ref.initialize(Z0[n], X[n]) if k == 0 else ref.step(Z0[n], X[n])
                      for n, ref in enumerate(refs)])
        np.testing.assert_allclose(loads[k], core._synthesize(U), rtol=1e-12, atol=1e-15)
    assert np.max(np.abs(loads[-1])) > 0


def test_state_rollback_is_exact(core):
    rng = np.random.default_rng(3)
    samples = [_station_values(core, rng)[1] * 1e-2 for _ in range(8)]
    core.reset()
    core.start(samples[0])
    for m in samples[1:4]:
        core.step(m)
    saved = core.get_state()
    first = [core.step(m) for m in samples[4:]]
    core.set_state(saved)
    again = [core.step(m) for m in samples[4:]]
    for a, b in zip(first, again):
        assert np.array_equal(a, b)


def test_nan_measurement_is_refused_and_changes_nothing(core):
    rng = np.random.default_rng(4)
    m = _station_values(core, rng)[1] * 1e-2
    core.reset()
    core.start(m)
    before = core.get_state()
    bad = m.copy()
    bad[4, 3] = np.nan
    with pytest.raises(MeasurementError, match=r"alpha_t\[4\] = nan is not finite"):
        core.step(bad)
    bad[4, 3] = np.inf
    with pytest.raises(MeasurementError, match="not finite"):
        core.step(bad)
    after = core.get_state()
    assert np.array_equal(before["buf"], after["buf"]) and after["steps"] == before["steps"]


def test_disabled_control_estimates_but_outputs_zero():
    c = PlateControllerCore(ControllerSettings(**{**FAST, "control_enabled": False}), dt=1e-3)
    rng = np.random.default_rng(5)
    m = _station_values(c, rng)[1] * 1e-2
    assert np.all(c.start(m) == 0.0)
    for _ in range(50):
        assert np.all(c.step(m) == 0.0)
    assert c.estimated_energy() > 0.0
    assert np.max(np.abs(c.estimated_fields())) > 0.0


@pytest.mark.parametrize("kwargs, match", [
    (dict(N=-1), "N = -1 must be an integer >= 0"),
    (dict(N=1.5), "N = 1.5 must be an integer"),
    (dict(N=8, stations=9), "N = 8 modes cannot be resolved"),
    (dict(delta=(1.0, 0.0, 1.0)), "delta2 = 0.0 must be > 0"),
    (dict(l=(1.0, 1.0, -2.0)), "L3"),
    (dict(control_enabled="yes"), "control_enabled"),
    (dict(kernel_dx=0.5), "kernel_dx"),
])
def test_bad_settings_are_refused(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        ControllerSettings(**kwargs)


def test_bad_design_model_is_refused():
    with pytest.raises(ParameterError, match="ordering"):
        ControllerSettings(params=PlateParameters(mu1=5.0))
