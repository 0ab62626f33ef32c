"""ARX estimation, simulation and refinement (seed eq. 2.54-2.57)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from logtool.errors import ConfigError, IdentificationError, NumericalWarning
from logtool.sysid import SEED_PLANT, ArxModel, fit_arx, refine_output_error
from logtool.sysid.arx import min_samples


def _prbs(n, hold, seed):
    rng = np.random.default_rng(seed)
    return np.repeat(rng.choice([-1.0, 1.0], n // hold + 1), hold)[:n]


def _noise_at_snr(clean, shape_a, snr_db, seed):
    """Noise filtered by 1/shape_a, scaled so that var(clean)/var(noise) = 10^(snr/10)."""
    rng = np.random.default_rng(seed)
    e = signal.lfilter([1.0], shape_a, rng.normal(size=clean.size))
    return e * np.std(clean) / np.std(e) / 10 ** (snr_db / 20)


def test_seed_plant_properties():
    # eq. 2.54-2.55: A = 1 - 1.8 z^-1 + 0.81 z^-2, B = 0.01 z^-2 -> DC gain 0.01/0.01 = 1, double pole 0.9
    m = SEED_PLANT
    assert m.dc_gain == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(np.abs(m.poles), [0.9, 0.9], atol=1e-6)
    assert m.is_stable
    assert m.ts_s == 0.01  # identified at 0.01 s (section 2.2.2, Table 3.1)
    assert m.dominant_time_constant_s == pytest.approx(-0.01 / np.log(0.9), rel=1e-6)
    # step response closed form by the recursion y(t) = 1.8 y(t-1) - 0.81 y(t-2) + 0.01 u(t-2)
    s = m.step_response(6)
    np.testing.assert_allclose(s, [0, 0, 0.01, 0.028, 0.0523, 0.08146], atol=1e-12)


def test_simulate_predict_match_difference_equation():
    u = _prbs(300, 7, 1)
    m = ArxModel(2, 2, 1, a=(-1.5, 0.6), b=(0.2, 0.1), ts_s=0.1, offset=0.3)
    y = np.zeros(u.size)
    y[:2] = [1.0, 2.0]
    for t in range(2, u.size):
        y[t] = 1.5 * y[t - 1] - 0.6 * y[t - 2] + 0.2 * u[t - 1] + 0.1 * u[t - 2] + 0.3
    np.testing.assert_allclose(m.simulate(u, y0=y[:2]), y, atol=1e-9)
    np.testing.assert_allclose(m.predict(u, y)[2:], y[2:], atol=1e-9)
    # at rest: constant input gives the equilibrium dc*u + offset/A(1)
    sim = m.simulate(np.full(50, 2.0))
    np.testing.assert_allclose(sim, m.dc_gain * 2.0 + 0.3 / 0.1, atol=1e-9)


def test_roundtrip_dict():
    m = ArxModel(2, 2, 1, a=(-1.8, 0.81), b=(0.0, 0.01), ts_s=0.05, offset=0.2)
    assert ArxModel.from_dict(m.to_dict()) == m


def test_seed_arx221_at_30db_equation_noise():
    # seeded: ARX noise structure (e/A) at 30 dB SNR, PRBS input; LS is consistent here.
    n = 20000
    u = _prbs(n, 20, 2)
    clean = SEED_PLANT.simulate(u)
    y = clean + _noise_at_snr(clean, SEED_PLANT.a_poly, 30, 3)
    m = fit_arx(u, y, na=2, nb=2, nk=1).model
    np.testing.assert_allclose(m.a[0], -1.8, rtol=0.02, err_msg="a1 within 2% (eq. 2.54)")
    np.testing.assert_allclose(m.a[1], 0.81, rtol=0.02, err_msg="a2 within 2% (eq. 2.54)")
    np.testing.assert_allclose(m.dc_gain, 1.0, rtol=0.02, err_msg="DC gain within 2%")


def test_seed_arx221_at_30db_output_noise_needs_refinement():
    # White measurement noise at 30 dB: equation-error LS is biased (a known ARX
    # property); the output-error refinement recovers the plant.
    n = 20000
    u = _prbs(n, 20, 4)
    clean = SEED_PLANT.simulate(u)
    y = clean + _noise_at_snr(clean, [1.0], 30, 5)
    plain = fit_arx(u, y).model
    ref = refine_output_error(plain, u, y)
    assert ref.improved and ref.converged
    m = ref.model
    np.testing.assert_allclose(m.a[0], -1.8, rtol=0.02, err_msg="refined a1 within 2%")
    np.testing.assert_allclose(m.a[1], 0.81, rtol=0.02, err_msg="refined a2 within 2%")
    np.testing.assert_allclose(m.dc_gain, 1.0, rtol=0.02, err_msg="refined DC gain within 2%")


def test_segments_never_cross_gaps():
    # Two segments at very different levels: joined, the jump would be an
    # equation; merged as experiments, the estimate is exact.
    m = ArxModel(2, 2, 1, a=(-1.2, 0.35), b=(0.1, 0.05), ts_s=1.0, offset=0.0)
    u1, u2 = _prbs(400, 5, 6), _prbs(400, 5, 7) + 50.0
    y1 = m.simulate(u1, y0=[0.0, 0.0])
    y2 = m.simulate(u2, y0=[-30.0, 10.0])
    est = fit_arx([(u1, y1), (u2, y2)], constant=False).model
    np.testing.assert_allclose(est.a, m.a, atol=1e-8)
    np.testing.assert_allclose(est.b, m.b, atol=1e-8)
    joined = fit_arx(np.concatenate((u1, u2)), np.concatenate((y1, y2)), constant=False).model
    assert not np.allclose(joined.a, m.a, atol=1e-4)


def test_too_few_samples_says_how_many():
    need = min_samples(2, 2, 1, True)
    u = _prbs(need - 1, 1, 1)
    with pytest.raises(IdentificationError, match=f"need at least {need} samples"):
        fit_arx(u, u)
    fit_arx(_prbs(need, 1, 2), _prbs(need, 1, 3))


def test_no_excitation_is_refused():
    u = np.full(500, 3.0)
    y = 3.0 + 0.01 * np.random.default_rng(0).normal(size=500)
    with pytest.raises(IdentificationError, match="not persistently exciting"):
        fit_arx(u, y)


def test_nan_is_refused():
    u = _prbs(100, 3, 1)
    y = u.copy()
    y[5] = np.nan
    with pytest.raises(IdentificationError, match="non-finite"):
        fit_arx(u, y)


def test_unstable_model_warns():
    m = ArxModel(1, 1, 1, a=(-1.05,), b=(0.1,))
    u = _prbs(200, 4, 1)
    y = m.simulate(u, y0=[0.0])
    with pytest.warns(NumericalWarning, match="unstable"):
        est = fit_arx(u, y, na=1, nb=1, nk=1, constant=False).model
    assert not est.is_stable


def test_bad_orders():
    with pytest.raises(ConfigError, match="nb"):
        ArxModel(2, 0, 1, a=(0.1, 0.2), b=())
    with pytest.raises(ConfigError, match="expected na"):
        ArxModel(2, 1, 1, a=(0.1,), b=(1.0,))


def test_fit_roundtrip_keeps_segment_offsets():
    # one constant per segment: the fit's dictionary carries them, and reads them back
    from logtool.sysid import ArxFit

    m = ArxModel(2, 2, 1, a=(-1.2, 0.35), b=(0.1, 0.05), ts_s=1.0)
    u1, u2 = _prbs(400, 5, 6), _prbs(400, 5, 7)
    fit = fit_arx([(u1, m.simulate(u1) + 1.0), (u2, m.simulate(u2) - 2.0)], constant="per-segment")
    assert len(fit.segment_offsets) == 2
    assert ArxFit.from_dict(fit.to_dict()) == fit
