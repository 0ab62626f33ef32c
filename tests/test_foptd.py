"""FOPTD and the DMC tuning rules (seed section 3.2.10)."""

from __future__ import annotations

import numpy as np
import pytest

from logtool.errors import ConfigError, IdentificationError, NumericalWarning
from logtool.sysid import Foptd, dmc_tuning, fit_arx, fit_foptd, foptd_from_arx, two_point
from logtool.sysid.foptd import crossing_times


def test_dmc_tuning_table_3_1():
    # eq. 3.107 Z(s) = 1.002 e^-0.0484s / (0.14436 s + 1) at T = 0.01 s -> Table 3.1: p = 78, c = 5
    t = dmc_tuning(1.002, 0.14436, 0.0484, 0.01)
    assert (t.p, t.c) == (78, 5)
    assert t.k == 6  # eq. 3.105: 0.0484/0.01 + 1 = 5.84 -> 6
    assert t.ts_s == 0.01


def test_two_point_eq_3_110_3_111():
    # eq. 3.110-3.111: t1 = 0.12, t2 = 0.22 -> tau = 0.142 s, delay = 0.063 s (seed rounds to 3 decimals)
    f = two_point(0.12, 0.22)
    assert f.tau_s == pytest.approx(0.142, abs=1e-3)
    assert f.delay_s == pytest.approx(0.063, abs=1e-3)


def test_two_point_exact_on_foptd():
    # crossing fractions 1-e^-0.4, 1-e^-1.1 make eq. 3.108-3.109 exact for an FOPTD
    f = Foptd(1.002, 0.14436, 0.0484)
    t = np.arange(0, 2, 1e-4)
    t1, t2 = crossing_times(t, f.step_response(t), 0.0, 1.002)
    g = two_point(t1, t2)
    assert g.tau_s == pytest.approx(0.14436, rel=1e-3)
    assert g.delay_s == pytest.approx(0.0484, rel=1e-2)


def test_dmc_tuning_rules_warn_and_validate():
    with pytest.warns(NumericalWarning, match="3.104"):
        dmc_tuning(1.0, 0.1, 0.1, 0.05)
    with pytest.raises(ConfigError, match="1..6"):
        dmc_tuning(1.0, 0.14, 0.05, 0.01, c=7)
    with pytest.raises(ConfigError, match="tau_s"):
        dmc_tuning(1.0, -1.0, 0.05, 0.01)


def test_fit_foptd_recovers_seeded():
    rng = np.random.default_rng(11)
    ts = 0.01
    true = Foptd(1.002, 0.14436, 0.0484, offset=2.0)
    u = np.repeat(rng.choice([0.0, 1.0], 60), 60)
    y = true.simulate(u, ts) + 0.005 * rng.normal(size=u.size)
    f = fit_foptd(u, y, ts)
    np.testing.assert_allclose(f.K, 1.002, rtol=0.02, err_msg="K")
    np.testing.assert_allclose(f.tau_s, 0.14436, rtol=0.05, err_msg="tau")
    np.testing.assert_allclose(f.delay_s, 0.0484, atol=0.005, err_msg="delay")


def test_foptd_from_arx_step():
    rng = np.random.default_rng(12)
    ts = 0.01
    true = Foptd(1.0, 0.2, 0.03)
    u = np.repeat(rng.choice([0.0, 1.0], 80), 80)
    y = true.simulate(u, ts)
    m = fit_arx(u, y, na=2, nb=2, nk=3, ts_s=ts).model
    for method in ("two-point", "least-squares"):
        f = foptd_from_arx(m, method)
        np.testing.assert_allclose(f.K, 1.0, rtol=0.02, err_msg=method)
        np.testing.assert_allclose(f.tau_s, 0.2, rtol=0.1, err_msg=method)
        np.testing.assert_allclose(f.delay_s, 0.03, atol=0.015, err_msg=method)


def test_foptd_fit_not_converging_is_an_error():
    rng = np.random.default_rng(13)
    u = np.repeat(rng.choice([0.0, 1.0], 20), 30)
    y = Foptd(1.0, 0.2, 0.03).simulate(u, 0.01)
    with pytest.raises(IdentificationError, match="did not converge"):
        fit_foptd(u, y, 0.01, max_nfev=2)


def test_two_point_rejects_bad_times():
    with pytest.raises(IdentificationError, match="t1 < t2"):
        two_point(0.3, 0.2)


def test_least_squares_foptd_of_a_dc_gain_1_model_has_gain_1():
    # The seed ARX221 (eq. 2.54-2.55, DC gain exactly 1): with a free offset and a single rest sample
    # the fit could trade gain for offset (it returned K 0.794); from rest the offset is 0, fixed.
    from logtool.sysid import SEED_PLANT

    f = foptd_from_arx(SEED_PLANT, "least-squares")
    np.testing.assert_allclose(f.K, 1.0, rtol=0.02, err_msg="least-squares FOPTD gain of a DC-gain-1 model")
    assert f.offset == 0.0
    # the two-point rule agrees on the time constant (0.151 s) within 5 %
    np.testing.assert_allclose(f.tau_s, foptd_from_arx(SEED_PLANT).tau_s, rtol=0.05, err_msg="tau")
    # the fixed offset is honoured by fit_foptd itself
    u = np.repeat([0.0, 1.0, 0.0, 1.0], 60)
    y = Foptd(2.0, 0.1, 0.02).simulate(u, 0.01)
    g = fit_foptd(u, y, 0.01, offset=0.0)
    np.testing.assert_allclose((g.K, g.tau_s), (2.0, 0.1), rtol=1e-3, err_msg="fit with a fixed offset")
    assert g.offset == 0.0


@pytest.mark.parametrize("delay_s", [0.0, 0.02, 0.0237, 0.063, 0.1])
def test_simulate_is_the_exact_zoh_of_the_continuous_step(delay_s):
    # closed form: a step held from t0 = m ts through K e^(-delay s)/(tau s + 1) is
    # y(t) = K (1 - e^(-(t - t0 - delay)/tau)) for t > t0 + delay, 0 before; a zero-order
    # hold loses nothing at the sample instants, so the discrete run must equal it there,
    # the fractional part of the delay included (linear interpolation was off by up to 1.1e-3 here)
    K, tau, ts, m = 2.0, 0.142, 0.01, 5
    u = np.r_[np.zeros(m), np.ones(95)]
    y = Foptd(K, tau, delay_s).simulate(u, ts)
    t = np.arange(u.size) * ts
    exact = Foptd(K, tau, delay_s).step_response(t - m * ts)
    np.testing.assert_allclose(y, exact, rtol=0, atol=1e-12, err_msg=f"delay {delay_s} s")


def test_simulate_equals_zoh_foptd_to_arx():
    from logtool.sysid.zoh import foptd_to_arx

    rng = np.random.default_rng(3)
    u = np.cumsum(rng.normal(size=400)) * 0.1
    f = Foptd(1.3, 0.2, 0.0437)
    arx = foptd_to_arx(f.K, f.tau_s, f.delay_s, 0.01)
    np.testing.assert_allclose(f.simulate(u, 0.01), arx.simulate(u), rtol=0, atol=1e-10)
