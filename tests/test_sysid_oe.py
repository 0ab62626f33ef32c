"""The output-error refinement of a loop's model and its noise model (logtool.sysid.oe), and the Welch spectra
of logtool.sysid.loops: true parameters recovered from seeded simulations, never worse than the static model."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from logtool.sysid import loops as L
from logtool.sysid import oe
from logtool.sysid.residual_tests import whiteness

# The truth of the seeded simulations: an output-error system with a coloured (AR(1)) disturbance,
# y = q^-2 (0.10 + 0.05 q^-1) / (1 - 1.5 q^-1 + 0.7 q^-2) u + e / (1 - 0.9 q^-1), e white (sd 0.05):
# poles 0.75 +- 0.37j, DC gain 0.15 / 0.2 = 0.75.
A_TRUE, B_TRUE, NK_TRUE, D_TRUE = np.array([-1.5, 0.7]), np.array([0.10, 0.05]), 2, np.array([-0.9])


def _oe_flight(seed: int, n: int = 4000, sigma: float = 0.05):
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.normal(size=n // 10 + 1), 10)[:n]
    g = signal.lfilter(np.concatenate((np.zeros(NK_TRUE), B_TRUE)), np.concatenate(([1.0], A_TRUE)), u)
    v = signal.lfilter([1.0], np.concatenate(([1.0], D_TRUE)), sigma * rng.normal(size=n))
    return u - u.mean(), g + v - (g + v).mean()


def _refine(u, y, na=2, nb=2, nk=NK_TRUE):
    arx = L.fit_arx(u, y, na, nb, nk)
    g, _ = L.static_gain(u, y)
    d, gd, _ = L.delay_baseline(u, y, 0.1)
    return arx, oe.refine(na, nb, oe.starts(na, nb, nk, arx.theta, g, (d, gd)), u, y, max_nfev=50)


def test_output_error_recovers_the_true_parameters():
    # truth: the module constants above (a closed form: the simulation's own coefficients)
    for seed in range(4):
        u, y = _oe_flight(seed)
        arx, f = _refine(u, y)
        np.testing.assert_allclose(f.a, A_TRUE, atol=0.03, err_msg=f"seed {seed}: refined a")
        np.testing.assert_allclose(f.b, B_TRUE, atol=0.01, err_msg=f"seed {seed}: refined b")
        assert L.dc_gain(f.a, f.b) == pytest.approx(0.75, rel=0.05), f"seed {seed}: refined DC gain"
        assert f.nk == NK_TRUE and f.start == "one-step ARX"
        # the disturbance's colour is found by the noise model: D = 1 - 0.9 q^-1 (first coefficient)
        assert f.d.size >= 1 and f.d[0] == pytest.approx(D_TRUE[0], abs=0.05), f"seed {seed}: noise model {f.d}"
        # and the one-step (equation-error) estimate the refinement started from is biased by that colour
        assert np.max(np.abs(arx.a - A_TRUE)) > 0.04, f"seed {seed}: one-step a {arx.a} unexpectedly unbiased"


def test_the_intervals_of_the_refined_model_cover_the_truth():
    # the prediction-error covariance with the noise model: the 95 % DC-gain interval holds 0.75 in most seeds
    hits = 0
    for seed in range(20):
        u, y = _oe_flight(100 + seed)
        _, f = _refine(u, y)
        fit = L.Arx(f.na, f.nb, f.nk, f.theta, f.cov, f.loss, u.size, "free-run simulation")
        lo, hi = L.intervals(fit, 0.1)["dc_gain_ci95"]
        hits += lo <= 0.75 <= hi
    assert hits >= 16, f"{hits} of 20 intervals cover the true DC gain"


def test_never_worse_than_the_static_model_on_the_estimation_data():
    # a static truth y = 0.8 u under a strongly coloured disturbance: the refined ARX(3,2) free-run loss is at
    # most the static gain's, which is a member of the family (a = 0, b = (g, 0))
    rng = np.random.default_rng(4)
    u = np.repeat(rng.normal(size=300), 5)
    y = 0.8 * u + signal.lfilter([1.0], [1.0, -0.97], 0.2 * rng.normal(size=u.size))
    u, y = u - u.mean(), y - y.mean()
    _, f = _refine(u, y, na=3, nb=2, nk=4)
    g, c = L.static_gain(u, y)
    e_static = (y - g * u - c)[f.skip:]
    assert f.loss <= float(e_static @ e_static) / e_static.size * (1 + 1e-12)
    assert f.loss <= f.start_loss


def test_a_start_the_optimiser_cannot_improve_is_kept():
    u, y = _oe_flight(9)
    th = np.concatenate((A_TRUE, B_TRUE))
    f = oe.refine(2, 2, [("one-step ARX", NK_TRUE, th)], u, y, max_nfev=0)
    np.testing.assert_array_equal(f.theta, th)
    assert f.loss == f.start_loss


def test_slow_drifting_modes_are_not_admitted():
    # a pole at 0.9995 (time constant 2000 samples) on 1000 samples: five time constants do not fit
    assert not oe.admissible([-0.9995], oe.max_modulus(1000))
    assert oe.admissible([-0.9], oe.max_modulus(1000))
    assert not oe.admissible([0.7])  # a real pole at -0.7: an oscillation at the sample rate


def test_innovations_of_the_box_jenkins_model_are_white_where_the_arx_residuals_are_not():
    u, y = _oe_flight(5, n=6000)
    k = 4000
    arx, f = _refine(u[:k], y[:k])
    # validation: the free-run output error of the refined model, then the innovations e = D v
    m = oe.max_lag(f.na, f.nb, f.nk)
    v = (y[k:] - oe.simulate_free(f.a, f.b, f.nk, u[k:], y[k:k + m]))[m:]
    assert whiteness(oe.innovations(f.d, v), 25).passed
    phi, target, _ = L._regressors(u[k:], y[k:], arx.na, arx.nb, arx.nk)
    assert not whiteness(target - phi @ arx.theta, 25).passed  # the one-step ARX leaves the colour in


@pytest.mark.parametrize("n, nper", [(1000, 125), (5000, 256), (777, 97)])
def test_welch_spectra_are_scipys(n, nper):
    rng = np.random.default_rng(n)
    u = rng.normal(size=n)
    y = np.convolve(u, [0.5, 0.3], "same") + rng.normal(size=n)
    f, puu, pyy, puy = L.welch_spectra(u, y, nper, 25.0)
    f2, p2 = signal.csd(u, y, fs=25.0, nperseg=nper)
    np.testing.assert_allclose(f, f2)
    np.testing.assert_allclose(puy, p2, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(puu, signal.welch(u, fs=25.0, nperseg=nper)[1], rtol=1e-10)
    np.testing.assert_allclose(pyy, signal.welch(y, fs=25.0, nperseg=nper)[1], rtol=1e-10)


def _loop_flight(seed: int, n: int = 1500):
    """A position loop at 0.1 s with a random truth of the loop's family (a static gain, a first or a second order,
    delay 0-3 samples), a coloured disturbance (AR(1), phi 0.5-0.98) and, in odd seeds, a step of the disturbance
    at 40 s (a load release) that no command explains."""
    rng = np.random.default_rng(seed)
    t = 0.1 * np.arange(n)
    u = np.repeat(rng.normal(size=n // 25 + 1), 25)[:n]
    kind, nk = seed % 3, int(rng.integers(0, 4))
    a = ([], [-0.9], [-1.6, 0.68])[kind]
    b = [rng.uniform(0.5, 1.5) * (1 + sum(a))]
    g = signal.lfilter(np.concatenate((np.zeros(nk), b)), np.concatenate(([1.0], a)), u)
    v = signal.lfilter([1.0], [1.0, -rng.uniform(0.5, 0.98)], rng.uniform(0.02, 0.3) * rng.normal(size=n))
    step = 0.5 * (t >= 40.0) if seed % 2 else 0.0
    return L.LoopData("position", "CTUN.DAlt", "CTUN.Alt", 0.1, t, u + 3.0, g + v + step + 3.0)


def test_the_loops_model_is_never_worse_than_static_on_the_estimation_data():
    # the static model y = g u + c is a member of the family and a start of the refinement, scored on the same
    # samples (estimation_skip = the refinement's skip) and segments: 30 seeded flights of random truths
    for seed in range(30):
        d = _loop_flight(seed)
        cuts = [(39.0, 50.0)] if seed % 2 else []
        v = L.identify_loop(d, None, cuts).values
        assert v["criterion"] == "free-run simulation"
        assert v["fit_estimation_pct"] >= v["fit_static_estimation_pct"] - 1e-9, (seed, v["refined_from"])
        assert len(v["estimation_lengths"]) == (2 if cuts else 1), seed
