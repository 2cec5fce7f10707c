"""The in-process controller: projection, loads, semantics of start/step, state, bad input."""
import math

import numpy as np
import pytest

from fmu_controller.controller import MEASUREMENTS, ControllerSettings, MeasurementError, PlateControllerCore
from fmu_controller.observer import ModalObserver, kernel_grid
from fmu_controller.observer_kernels import ObserverDesign
from fmu_controller.output_feedback import OutputFeedback
from fmu_controller.kernels import StateFeedbackDesign, feedback_gains
from fmu_controller.state_feedback import StateFeedbackLaw
from fmu_common import ParameterError, PlateParameters

FAST = dict(N=2, stations=9, observer_nx=16, kernel_dx=0.04, delta=(2.0, 2.0, 2.0), l=(20.0, 20.0, 20.0))
#: Rows of MEASUREMENTS that are sine series in y (w, alpha and their rates, at both edges).
SINE = {"w", "w_t", "w_x", "alpha", "alpha_t", "alpha_x", "act_w", "act_w_t", "act_alpha", "act_alpha_t"}


@pytest.fixture(scope="module", params=[False, True], ids=["paper", "collocated"])
def core(request):
    return PlateControllerCore(ControllerSettings(**FAST, collocated=request.param), dt=1e-3)


def _station_values(core, rng):
    """Sampled modal sums n <= N with known coefficients, in MEASUREMENTS order (15 rows)."""
    N, y, L = core.settings.N, core.transform.y, core.settings.params.L
    n = np.arange(N + 1)
    c = rng.normal(size=(len(MEASUREMENTS), N + 1))
    sin = np.sin(np.outer(n, np.pi * y / L))
    cos = np.cos(np.outer(n, np.pi * y / L))
    rows = []
    for k, name in enumerate(MEASUREMENTS):
        if name in SINE:
            c[k, 0] = 0.0  # sine modes: n = 0 is absent
        rows.append(c[k] @ (sin if name in SINE else cos))
    return c, np.array(rows)


def test_modal_measurements_recover_the_modes(core):
    c, meas = _station_values(core, np.random.default_rng(1))
    held = np.random.default_rng(7).normal(size=(core.settings.N + 1, 3))
    y = core.modal_measurements(meas, held)
    p = core.settings.params
    i = {name: k for k, name in enumerate(MEASUREMENTS)}
    expect_Z0 = np.stack([c[i["w_x"]] + np.sqrt(p.eps) * c[i["w_t"]],
                          c[i["alpha_x"]] + np.sqrt(p.mu1) * c[i["alpha_t"]],
                          c[i["beta_x"]] + np.sqrt(p.mu2) * c[i["beta_t"]]], axis=1)
    expect_X = np.stack([c[i["w"]], c[i["alpha"]], c[i["beta"]]], axis=1)
    np.testing.assert_allclose(y[:, :3], expect_Z0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(y[:, 3:6], expect_X, rtol=0, atol=1e-12)
    if not core.settings.collocated:
        assert y.shape == (core.settings.N + 1, 6)
        return
    # Y(1) through the x = 1 conditions w_x = alpha + U1/b, alpha_x = U2, beta_x = -k alpha + U3,
    # with the loads that were held (docs/collocated.md, section 2)
    from fmu_controller.riemann import RiemannModel
    for n in range(core.settings.N + 1):
        m = RiemannModel(p, n)
        a1 = c[i["act_alpha"], n]
        U1, U2, U3 = held[n]
        w_x, alpha_x, beta_x = a1 + U1 / m.b, U2, U3 - m.k * a1
        expect_Y1 = [float(m.k2(1.0)) * (w_x - m.se * c[i["act_w_t"], n]),
                     alpha_x - m.s1 * c[i["act_alpha_t"], n], beta_x - m.s2 * c[i["act_beta_t"], n]]
        np.testing.assert_allclose(y[n, 6:9], expect_Y1, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(y[n, 9], a1, rtol=0, atol=1e-12)


def test_paper_design_takes_the_free_edge_rows_alone():
    c = PlateControllerCore(ControllerSettings(**FAST, collocated=False), dt=1e-3)
    _, meas = _station_values(c, np.random.default_rng(8))
    np.testing.assert_array_equal(c.modal_measurements(meas[:9]), c.modal_measurements(meas))
    cc = PlateControllerCore(ControllerSettings(**FAST, collocated=True), dt=1e-3)
    with pytest.raises(MeasurementError, match=r"shape \(15, 9\), got \(9, 9\)"):
        cc.start(meas[:9])


def test_zero_measurements_give_zero_loads(core):
    core.reset()
    zero = np.zeros((len(MEASUREMENTS), core.settings.stations))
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
    cond = "collocated" if s.collocated else "corrected"
    for n in range(s.N + 1):
        ob = ModalObserver(s.params, n, ObserverDesign(s.l, x1_condition=cond), nx=s.observer_nx, dt=1e-3,
                           kernel_nx=kernel_grid(s.observer_nx))
        law = StateFeedbackLaw(feedback_gains(s.params, n, StateFeedbackDesign(s.delta), dx=s.kernel_dx), ob.x)
        hold = (s.x1_extrapolation, s.x1_extrapolation_order) if s.collocated else (0.0, 1)
        refs.append(OutputFeedback.from_law(ob, law, *hold))
    held = np.zeros((s.N + 1, 3))     # the modal loads the plant held while each sample was taken
    for k, m in enumerate(samples):
        y = core.modal_measurements(m, held)
        U = np.array([(ref.initialize if k == 0 else ref.step)(*np.split(y[n], [3, 6, 9])[:2 + 2 * s.collocated])
                      for n, ref in enumerate(refs)])
        U *= core.ramp(k)               # the soft start; the observers are told the applied loads
        for ref, u in zip(refs, U):
            ref.observer._buf[ref.observer.n_state + 2 * ref.observer.n_meas:] = u
        np.testing.assert_allclose(loads[k], core._synthesize(U), rtol=1e-12, atol=1e-15)
        held = U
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
    bad = m.copy()
    bad[MEASUREMENTS.index("act_beta_t"), 2] = -np.inf     # refused by both designs
    with pytest.raises(MeasurementError, match=r"act_beta_t\[3\] = -inf is not finite"):
        core.step(bad)
    after = core.get_state()
    assert np.array_equal(before["x"], after["x"]) and after["steps"] == before["steps"]
    assert np.array_equal(before["U"], after["U"])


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
    (dict(collocated=1), "collocated = 1 must be a bool"),
    (dict(x1_extrapolation=1.5), "x1_extrapolation = 1.5 must be a number in"),
    (dict(x1_extrapolation=float("nan")), "x1_extrapolation"),
    (dict(load_ramp=-1.0), "load_ramp = -1.0 must be a time"),
    (dict(kernel_dx=0.5), "kernel_dx"),
])
def test_bad_settings_are_refused(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        ControllerSettings(**kwargs)


def test_bad_design_model_is_refused():
    with pytest.raises(ParameterError, match="ordering"):
        ControllerSettings(params=PlateParameters(mu1=5.0))


def test_paper_design_reproduces_the_pinned_outputs():
    """collocated=False is the paper's design as it was before the collocated variant.

    The reference was computed by ``tests/data/make_paper_design_reference.py`` on the tree
    before the variant existed (docstring there), with the dense propagators, which
    ``step_realization="dense"`` still runs (the Schur step agrees to rounding:
    ``test_schur_step_equals_the_dense_step``). It was written on another machine: per
    family (U1, U2, U3, w_hat, alpha_hat, beta_hat, energy_hat) within the bound of
    :mod:`pin_compare`; here the loads differ from it by 1.4e-17 (values 5.9e-2), as the
    tree that wrote it does on this machine (``docs/reproducibility.md``, section 2).
    """
    from pathlib import Path

    from pin_compare import assert_close_by_family

    ref = np.load(Path(__file__).parent / "data" / "paper_design_reference.npz")
    core = PlateControllerCore(ControllerSettings(N=3, observer_nx=25, kernel_dx=0.02, delta=(2.0, 2.0, 2.0),
                                                  l=(20.0, 20.0, 20.0), collocated=False,
                                                  step_realization="dense"), dt=1e-3)
    samples = ref["samples"]
    loads = np.array([core.start(samples[0])] + [core.step(m) for m in samples[1:]])

    def families(loads: np.ndarray, fields: np.ndarray, energy: float) -> dict:
        return {"U1": loads[:, 0], "U2": loads[:, 1], "U3": loads[:, 2], "w_hat": fields[0],
                "alpha_hat": fields[1], "beta_hat": fields[2], "energy_hat": energy}

    assert_close_by_family(families(loads, core.estimated_fields(), core.estimated_energy()),
                           families(ref["loads"], ref["fields"], float(ref["energy_hat"])))
    assert np.abs(loads).max() > 1e-2          # not a comparison of zeros


@pytest.mark.parametrize("collocated, order", [(True, 2), (True, 3), (False, 2)],
                         ids=["collocated", "collocated-order3", "paper"])
def test_schur_step_equals_the_dense_step(collocated, order):
    """The Schur realization (default) gives the dense propagators' loads and estimates to rounding,
    over a long run with the soft start, the extrapolation and a change of the sample time. The
    Schur realization steps mode 0's live states only (fmu_controller/live_states.py); the
    dense one steps them all."""
    kw = dict(FAST, collocated=collocated, load_ramp=0.01, x1_extrapolation_order=order)
    dense = PlateControllerCore(ControllerSettings(**kw, step_realization="dense"), dt=1e-3)
    schur = PlateControllerCore(ControllerSettings(**kw), dt=1e-3)
    assert schur.realization.kind == "schur" and dense.realization.kind == "dense"
    rng = np.random.default_rng(11)
    samples = [_station_values(dense, rng)[1] * 1e-2 for _ in range(40)]
    a = [dense.start(samples[0])] + [dense.step(m) for m in samples[1:20]]
    b = [schur.start(samples[0])] + [schur.step(m) for m in samples[1:20]]
    dense.set_dt(2e-3)
    schur.set_dt(2e-3)
    a += [dense.step(m) for m in samples[20:]]
    b += [schur.step(m) for m in samples[20:]]
    scale = np.abs(a).max()
    assert scale > 1e-3
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(schur.realization.observer_states(), dense.realization.observer_states(),
                               rtol=0, atol=1e-12 * np.abs(dense.realization.observer_states()).max())
    np.testing.assert_allclose(schur.estimated_energy(), dense.estimated_energy(), rtol=1e-10, atol=0)


def test_soft_start_ramps_the_loads_and_ends():
    """load_ramp = T: the first loads are zero, they rise like (1 - cos(pi t/T))/2, and after T the gain is 1."""
    c = PlateControllerCore(ControllerSettings(**FAST, load_ramp=0.005), dt=1e-3)
    assert c.ramp(0) == 0.0 and c.ramp(5) == 1.0 and c.ramp(50) == 1.0
    np.testing.assert_allclose([c.ramp(k) for k in range(1, 5)], 0.5 * (1 - np.cos(np.pi * np.arange(1, 5) / 5)),
                               rtol=1e-15, atol=0)
    _, m = _station_values(c, np.random.default_rng(9))
    assert np.all(c.start(m * 1e-2) == 0.0)
    assert np.abs(c.step(m * 1e-2)).max() > 0.0
    paper = PlateControllerCore(ControllerSettings(**FAST, collocated=False, load_ramp=0.005), dt=1e-3)
    assert paper.ramp(0) == 1.0                        # the paper's design ignores it


@pytest.mark.parametrize("collocated", [False, True], ids=["paper", "collocated"])
def test_observer_gains_act_on_the_estimate_only(collocated):
    """docs/observer.md, section 8: l1..l3 set how fast the estimated free-edge state Xh (which starts at
    0) reaches the measured X, exp(-L_i t/sqrt(.)), and do not change the loads in either design."""
    from pathlib import Path

    samples = np.load(Path(__file__).parent / "data" / "paper_design_reference.npz")["samples"]
    if collocated:  # the actuated-edge inputs, at rest
        samples = np.concatenate([samples, np.zeros((samples.shape[0], 6, samples.shape[2]))], axis=1)
    p = PlateParameters()
    loads, errors = {}, {}
    for l in (5.0, 20.0):
        core = PlateControllerCore(ControllerSettings(N=3, observer_nx=25, kernel_dx=0.02, delta=(2.0, 2.0, 2.0),
                                                      l=(l, l, l), collocated=collocated), dt=1e-3)
        out, err = [core.start(samples[0])], []
        for m in samples[1:]:
            out.append(core.step(m))
            f = core.estimated_fields()  # (w, alpha, beta) x rows x stations; row 0 is x = 0
            err.append([np.abs(f[k, 0] - m[row]).max() for k, row in enumerate((0, 3, 6))])
        loads[l], errors[l] = np.array(out), np.array(err)
    # the same process, the same inputs: the gains do not reach the loads at all
    np.testing.assert_array_equal(loads[5.0], loads[20.0])
    assert np.abs(loads[5.0]).max() > 1e-3  # not a comparison of zeros
    t = np.arange(1, samples.shape[0]) * 1e-3
    fit = t >= 0.02
    for l in (5.0, 20.0):
        for k, inertia in enumerate((p.eps, p.mu1, p.mu2)):
            rate = -np.polyfit(t[fit], np.log(errors[l][fit, k]), 1)[0]
            # measured: 5 to 6 digits; 1e-3 leaves room for the kernel grid and the machine
            np.testing.assert_allclose(rate, l / math.sqrt(inertia), rtol=1e-3)
