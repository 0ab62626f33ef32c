"""A verdict on an identified model: ``accepted``, ``caution`` or ``rejected``, with the reasons.

Every check uses what identification already measured; each gives a level
(``ok``, ``caution`` or ``rejected``) and one sentence, and the verdict is the
worst level.  The bounds, written down:

* **Validation fit against the static baseline** (free-run fit on the
  validation data, MATLAB ``compare``; the seed's Table 2.4 figure): a
  dynamic model must beat ``y = g u + c`` by :data:`FIT_MARGIN_PCT` points to
  be worth its dynamics; by less is ``caution``, not at all ``rejected``.
* **Poles**: an unstable model is ``rejected``.  A negative real pole below
  :data:`NEGATIVE_POLE` makes the step response alternate from one sample to
  the next, which a sampled altitude loop does not do: ``caution``.
* **DC gain** of an altitude-command -> altitude model: a loop with integral
  action follows its command, gain 1; within :data:`DC_GAIN_OK` ``ok``,
  within :data:`DC_GAIN_POSSIBLE` ``caution``, else (or not positive)
  ``rejected``.  Other plants (throttle -> climb rate) are not bounded.
* **Time constant** (of the slowest pole): shorter than one sample cannot be
  resolved, longer than :data:`TAU_MAX_S` is no altitude loop: ``caution``.
* **Residuals** (validation data): not white, or correlated with past
  inputs, outside the 99 % bounds the report draws (:mod:`logtool.sysid.validation`):
  ``caution``.
* **Validation data**: shorter than :data:`VALIDATION_TAUS` time constants
  (or :data:`MIN_VALIDATION_S`) shows too little of the response to judge
  the fit by: ``caution``.
* **The untrimmed holding interval**: a model whose fit there does not beat
  the static baseline there was made by the trimming: ``caution``.

:func:`worse` says in which checks a refined model is worse than the plain ARX
(then it is not preferred).
"""

from __future__ import annotations

import math

from ..formats.model import ACCEPTED, CAUTION, REJECTED

FIT_MARGIN_PCT = 5.0
NEGATIVE_POLE = -0.5
DC_GAIN_OK = (0.8, 1.25)
DC_GAIN_POSSIBLE = (0.5, 2.0)
TAU_MAX_S = 60.0
VALIDATION_TAUS = 5.0
MIN_VALIDATION_S = 5.0
LEVELS = ("ok", "caution", "rejected")
#: level -> the file's verdict word (:data:`logtool.formats.model.VERDICTS`)
VERDICTS = {"ok": ACCEPTED, "caution": CAUTION, "rejected": REJECTED}


def _rank(level: str) -> int:
    return LEVELS.index(level)


def _pct(x) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.1f}%"


def checks(model, name: str, val_fit: float, static_fit: float, residuals=None, whole: dict | None = None,
           altitude_plant: bool = True, validation_s: float | None = None) -> dict[str, tuple[str, str]]:
    """Check name -> ``(level, sentence)`` for ``model`` (an :class:`~logtool.sysid.arx.ArxModel`).

    ``val_fit``/``static_fit``: free-run validation fits (%) of the model and
    of the static baseline; ``residuals``: its
    :class:`~logtool.sysid.validation.ResidualAnalysis` on the validation
    data; ``whole``: the model file's ``whole_interval`` section;
    ``validation_s``: the length of the validation data (s).
    """
    out: dict[str, tuple[str, str]] = {}
    d = val_fit - static_fit if math.isfinite(val_fit) and math.isfinite(static_fit) else math.nan
    if not math.isfinite(d):
        out["fit"] = ("rejected", f"{name}: no validation fit to compare with the static baseline")
    elif d >= FIT_MARGIN_PCT:
        out["fit"] = ("ok", f"{name} validation fit {_pct(val_fit)} beats the static baseline "
                            f"{_pct(static_fit)} by {d:.1f} points (margin {FIT_MARGIN_PCT:g})")
    elif d > 0:
        out["fit"] = ("caution", f"{name} validation fit {_pct(val_fit)} beats the static baseline "
                                 f"{_pct(static_fit)} by only {d:.1f} points (margin {FIT_MARGIN_PCT:g})")
    else:
        out["fit"] = ("rejected", f"{name} validation fit {_pct(val_fit)} does not beat the static baseline "
                                  f"y = g u + c ({_pct(static_fit)})")
    poles = list(model.poles)
    moduli = ", ".join(f"{abs(p):.3f}" for p in poles)
    alternating = [p for p in poles if abs(p.imag) < 1e-9 and p.real < NEGATIVE_POLE]
    if not model.is_stable:
        out["poles"] = ("rejected", f"{name} is unstable (pole moduli {moduli})")
    elif alternating:
        out["poles"] = ("caution", f"{name} has a negative real pole at {alternating[0].real:.3f}: its step "
                                   "response alternates sample to sample, which an altitude loop does not do")
    else:
        out["poles"] = ("ok", f"{name} is stable (pole moduli {moduli}), no alternating pole")
    g = model.dc_gain
    if not altitude_plant:
        out["dc_gain"] = ("ok", f"DC gain {g:.3g} not bounded: the input is not an altitude command")
    elif not (math.isfinite(g) and g > 0):
        out["dc_gain"] = ("rejected", f"{name} DC gain {g:.3g}: an altitude loop follows its command (gain > 0)")
    elif DC_GAIN_OK[0] <= g <= DC_GAIN_OK[1]:
        out["dc_gain"] = ("ok", f"{name} DC gain {g:.3f} within {DC_GAIN_OK[0]:g}-{DC_GAIN_OK[1]:g} "
                                "(an altitude loop with integral action has 1)")
    elif DC_GAIN_POSSIBLE[0] <= g <= DC_GAIN_POSSIBLE[1]:
        out["dc_gain"] = ("caution", f"{name} DC gain {g:.3f} outside {DC_GAIN_OK[0]:g}-{DC_GAIN_OK[1]:g} "
                                     "(an altitude loop with integral action has 1)")
    else:
        out["dc_gain"] = ("rejected", f"{name} DC gain {g:.3f} outside the possible "
                                      f"{DC_GAIN_POSSIBLE[0]:g}-{DC_GAIN_POSSIBLE[1]:g}")
    tau = model.dominant_time_constant_s
    if not model.is_stable:
        out["time_constant"] = ("rejected", f"{name}: no time constant (unstable)")
    elif tau < model.ts_s:
        out["time_constant"] = ("caution", f"{name} time constant {tau:.3g} s is shorter than one sample "
                                           f"({model.ts_s:g} s): the data cannot resolve it")
    elif tau > TAU_MAX_S:
        out["time_constant"] = ("caution", f"{name} time constant {tau:.3g} s is longer than {TAU_MAX_S:g} s: "
                                           "no altitude loop is that slow")
    else:
        out["time_constant"] = ("ok", f"{name} time constant {tau:.3g} s")
    if validation_s is not None:
        need = max(MIN_VALIDATION_S, VALIDATION_TAUS * tau) if math.isfinite(tau) else MIN_VALIDATION_S
        if validation_s < need:
            out["validation_data"] = ("caution", f"only {validation_s:.1f} s of validation data, under "
                                                 f"{need:.1f} s (max of {MIN_VALIDATION_S:g} s and "
                                                 f"{VALIDATION_TAUS:g} time constants)")
        else:
            out["validation_data"] = ("ok", f"{validation_s:.1f} s of validation data")
    if residuals is not None:
        out["whiteness"] = ("ok" if residuals.white else "caution",
                            f"{name} residuals: {residuals.whiteness_verdict}")
        out["cross_correlation"] = ("ok" if residuals.independent else "caution",
                                    f"{name} residuals: {residuals.independence_verdict}")
    if whole and "validation" in whole:
        wv, ws = whole.get("validation"), whole.get("validation_static_baseline")
        if wv is not None and ws is not None and math.isfinite(wv) and math.isfinite(ws) and wv <= ws:
            out["untrimmed"] = ("caution", f"on the untrimmed holding interval the ARX fit {_pct(wv)} does not beat "
                                           f"the static baseline {_pct(ws)}: the model depends on the trimming")
        else:
            out["untrimmed"] = ("ok", f"on the untrimmed holding interval the ARX fit {_pct(wv)} beats the "
                                      f"static baseline {_pct(ws)}")
    elif whole and "error" in whole:
        out["untrimmed"] = ("caution", f"no model on the untrimmed holding interval: {whole['error']}")
    return out


def verdict(found: dict[str, tuple[str, str]]) -> tuple[str, list[str]]:
    """``(verdict, reasons)``: the worst level as ``accepted``/``caution``/``rejected``, and every
    check as ``"level: sentence"``, the worst first."""
    worst = max((lvl for lvl, _ in found.values()), key=_rank, default="ok")
    items = sorted(found.values(), key=lambda x: -_rank(x[0]))
    return VERDICTS[worst], [f"{lvl}: {text}" for lvl, text in items]


def worse(refined: dict, arx: dict) -> list[str]:
    """The checks in which ``refined`` is worse than ``arx`` (names)."""
    return [k for k in refined if k in arx and _rank(refined[k][0]) > _rank(arx[k][0])]
