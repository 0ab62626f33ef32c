"""The verdict on a model: each check against its stated bound (logtool.sysid.verdict)."""

from __future__ import annotations

from types import SimpleNamespace

from logtool.sysid import ArxModel
from logtool.sysid import verdict as V

# poles 0.9 and 0.5 (a = -(0.9 + 0.5), 0.9 * 0.5), b chosen for DC gain 1: b1 + b2 = 1 + a1 + a2 = 0.05
GOOD = ArxModel(2, 2, 1, a=(-1.4, 0.45), b=(0.03, 0.02), ts_s=0.1)
WHITE = SimpleNamespace(white=True, independent=True, whiteness_verdict="white", independence_verdict="independent")


def _levels(model, fit=90.0, static=60.0, res=WHITE, **kw):
    return {k: v[0] for k, v in V.checks(model, "ARX", fit, static, res, **kw).items()}


def test_a_good_model_is_accepted():
    found = V.checks(GOOD, "ARX", 90.0, 60.0, WHITE, validation_s=30.0)
    assert {v[0] for v in found.values()} == {"ok"}, found
    verdict, reasons = V.verdict(found)
    assert verdict == "accepted" and all(r.startswith("ok: ") for r in reasons)


def test_fit_margin_against_the_static_baseline():
    assert _levels(GOOD, 90.0, 60.0)["fit"] == "ok"
    assert _levels(GOOD, 62.0, 60.0)["fit"] == "caution"  # beats by 2 < 5 points
    assert _levels(GOOD, 59.0, 60.0)["fit"] == "rejected"
    assert _levels(GOOD, float("nan"), 60.0)["fit"] == "rejected"


def test_unstable_and_alternating_poles():
    unstable = ArxModel(2, 2, 1, a=(-2.05, 1.06), b=(0.05, 0.0), ts_s=0.1)  # poles 1.0, 1.05
    assert _levels(unstable)["poles"] == "rejected"
    # poles 0.99 and -0.95 (the refined model of copter-3.4.4-rc1: a sign-alternating step response)
    alt = ArxModel(2, 2, 1, a=(-0.04, -0.9405), b=(0.5, -0.48), ts_s=0.1)
    assert _levels(alt)["poles"] == "caution"
    assert V.verdict(V.checks(unstable, "ARX", 90, 60, WHITE))[0] == "rejected"


def test_dc_gain_and_time_constant_ranges():
    def gain(g):
        return ArxModel(2, 2, 1, a=(-1.4, 0.45), b=(0.03 * g, 0.02 * g), ts_s=0.1)

    assert _levels(gain(1.0))["dc_gain"] == "ok"
    assert _levels(gain(1.9))["dc_gain"] == "caution"
    assert _levels(gain(3.0))["dc_gain"] == "rejected"
    assert _levels(gain(-1.0))["dc_gain"] == "rejected"
    assert _levels(gain(3.0), altitude_plant=False)["dc_gain"] == "ok"  # throttle -> climb rate: unbounded
    slow = ArxModel(1, 1, 1, a=(-0.999,), b=(0.001,), ts_s=0.1)  # tau = -0.1 / ln 0.999 = 100 s
    assert _levels(slow)["time_constant"] == "caution"
    fast = ArxModel(1, 1, 1, a=(-0.1,), b=(0.9,), ts_s=0.1)  # tau = 0.043 s < one sample
    assert _levels(fast)["time_constant"] == "caution"


def test_residuals_validation_length_and_untrimmed():
    bad = SimpleNamespace(white=False, independent=False, whiteness_verdict="not white",
                          independence_verdict="correlated")
    lv = _levels(GOOD, res=bad)
    assert lv["whiteness"] == "caution" and lv["cross_correlation"] == "caution"
    # tau of GOOD: -0.1 / ln 0.9 = 0.95 s; 5 tau = 4.7 s < the 5-s minimum
    assert _levels(GOOD, validation_s=4.0)["validation_data"] == "caution"
    assert _levels(GOOD, validation_s=6.0)["validation_data"] == "ok"
    # copter-3.3-althold: untrimmed ARX -762.8 % against a static 84.3 %
    lv = _levels(GOOD, whole={"validation": -762.8, "validation_static_baseline": 84.3})
    assert lv["untrimmed"] == "caution"


def test_refined_worse_in_a_check_is_named():
    arx = V.checks(GOOD, "ARX", 90, 60, WHITE)
    alt = ArxModel(2, 2, 1, a=(-0.04, -0.9405), b=(0.5, -0.48), ts_s=0.1)
    ref = V.checks(alt, "refined", 92, 60, WHITE)
    assert "poles" in V.worse(ref, arx) and V.worse(arx, arx) == []
    verdict, reasons = V.verdict(ref)
    assert reasons[0].startswith("caution") or reasons[0].startswith("rejected")
