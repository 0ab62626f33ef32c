"""The dissertation's checkable claims beside logtool's values (``logtool reproduce``).

Each :class:`ClaimRow` puts one claim of the seed beside what logtool
computes with the seed's own parameters, a status (``reproduced``, ``partly``,
``not reproduced``, or ``not comparable`` where the two numbers measure
different things) and the reason in numbers.  Nothing is tuned to reach the
seed: where it gives a parameter it is used, elsewhere the documented
defaults of :mod:`logtool.control.config` and :mod:`logtool.replay`.  No
row's status rests on a circular check (a model refined on its own output, a
timing on other hardware).

Rows (see the functions of the same names):

* :func:`table_3_1`: eq. 3.103-3.106 on eq. 3.107 at T = 0.01 s -> p 78, c 5.
* :func:`eq_3_110`: the two-point FOPTD (eq. 3.108-3.109) of the ARX221's
  step response at its 0.01 s -> tau 0.142 s, delay 0.063 s.
* :func:`eq_3_72`: eq. 3.72 / 3.75's ``0.86`` against eq. 2.54's ``0.81``.
* :func:`table_2_3`: output-error refinement (eq. 2.58) on the only data the
  seed prints (Figure 2.13), from the seed's start (0), b1/b2 noted.
* :func:`section_3_1_9`: RLS with lambda 0.98, rho 1000 (eq. 3.52-3.53).
* :func:`section_3_2_10`, :func:`alpha_trend`, :func:`p65_undershoot`,
  :func:`tracking`: DMC p 5, c 5, r 0.5, alpha 0.7 from rest; the alpha
  trend of Figure 3.19; the p = 65 undershoot of Figure 3.15; ramp and sine
  tracking (Figures 3.20-3.21).
* :func:`mrac_c_tuning`: section 4.1.2's C.
* :func:`ordering_runs` / :func:`ordering_row`: section 4.1.4's ordering over
  seeds, with ties, three PID baselines, at 0.01 s and the seed's 0.025 s
  (section 4.1.5); :func:`section_4_1_3`, :func:`table_4_3_row`,
  :func:`figure_4_48` from the same replays; :func:`noise_sensitivity`
  (section 5.1); :func:`supervisor_detection` (the supervisor in noise).
* :func:`table_4_4`: the ADMC/PID step-time ratio, ``not comparable``.

:func:`figure_4_2` gives the supervisor's ``k(t)`` and the RLS ``a1(t)``
across a parameter change of the seed plant (Figure 4.2), for the report.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass

import numpy as np

from ..control.registry import make_controller
from ..formats import reproduce as reproduce_format
from ..metrics import BAND_M
from ..sysid.arx import ArxModel, refine_output_error
from ..sysid.foptd import crossing_times, dmc_tuning, foptd_from_arx
from ..sysid.rls import RecursiveLeastSquares
from .loop import run_loop
from .plants import SEED_FOPTD, SEED_TS_S, seed_plant

#: ``reproduce.json``'s schema and version (:mod:`logtool.formats.reproduce`)
SCHEMA = (reproduce_format.SCHEMA, reproduce_format.VERSION)
STATUSES = reproduce_format.STATUSES


@dataclass(frozen=True)
class ClaimRow:
    """One claim of the seed beside logtool's value."""

    claim: str
    section: str
    seed_value: str
    logtool_value: str
    status: str
    why: str

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status {self.status!r}: expected one of {', '.join(STATUSES)}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ClaimRow":
        return cls(**{f.name: str(d[f.name]) for f in dataclasses.fields(cls)})


@dataclass(frozen=True)
class Reproduction:
    """The rows, the replay records behind the section 4 rows and the Figure 4.2 traces."""

    rows: tuple
    records: tuple
    figure_4_2: dict

    def to_dict(self) -> dict:
        """``reproduce.json``'s content (:class:`logtool.formats.reproduce.ReproduceFile`, checked)."""
        return self.file().to_dict()

    def file(self) -> reproduce_format.ReproduceFile:
        return reproduce_format.ReproduceFile.of(self.rows, self.records, self.figure_4_2)

    @classmethod
    def from_dict(cls, d: dict) -> "Reproduction":
        f = reproduce_format.ReproduceFile.from_dict(d, "reproduce.json")
        return cls(tuple(ClaimRow.from_dict(r.to_dict()) for r in f.rows), f.records,
                   {} if f.figure_4_2 is None else f.figure_4_2.to_dict())


def seed_arx() -> ArxModel:
    """ARX221 of eq. 2.54-2.55 at its own 0.01 s (the ``seed-arx`` replay plant)."""
    return seed_plant("seed-arx")


def _status(ok: bool, part: bool = False) -> str:
    return "reproduced" if ok else ("partly" if part else "not reproduced")


def _fmt(v, unit="", nd=3) -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{nd}f}{unit}"


# ----------------------------------------------------------------------------- chapters 2 and 3
def table_3_1() -> ClaimRow:
    """Eq. 3.103-3.106 on eq. 3.107 at T = 0.01 s."""
    t = dmc_tuning(SEED_FOPTD["K"], SEED_FOPTD["tau_s"], SEED_FOPTD["delay_s"], SEED_TS_S)
    ok = (t.p, t.c) == (78, 5)
    return ClaimRow(
        "DMC tuning of the altitude FOPTD (eq. 3.107) at T = 0.01 s", "Table 3.1, eq. 3.105-3.106",
        "p 78, c 5", f"p {t.p}, c {t.c}", _status(ok),
        f"k = round(0.0484/0.01) + 1 = {t.k}; p = round(5 x 0.14436/0.01) + k = {t.p - t.k} + {t.k} = {t.p}")


def eq_3_110() -> ClaimRow:
    """Two-point FOPTD of ARX221's step response at 0.01 s; tolerance one sample (0.01 s)."""
    plant = seed_arx()
    fo = foptd_from_arx(plant)
    y = plant.step_response(400)
    t1, t2 = crossing_times(np.arange(y.size) * plant.ts_s, y, 0.0, plant.dc_gain)
    d_tau, d_del = fo.tau_s - 0.142, fo.delay_s - 0.063
    ok = abs(d_tau) <= SEED_TS_S and abs(d_del) <= SEED_TS_S
    return ClaimRow(
        "FOPTD from the step response of the identified altitude model", "eq. 3.108-3.111",
        "t1 0.12 s, t2 0.22 s: tau 0.142 s, delay 0.063 s",
        f"t1 {t1:.3f} s, t2 {t2:.3f} s: tau {fo.tau_s:.3f} s, delay {fo.delay_s:.3f} s", _status(ok),
        f"tau {d_tau:+.4f} s, delay {d_del:+.4f} s from the seed's (tolerance one 0.01-s sample: the seed "
        "reads t1, t2 off its plot to 0.01 s)")


def eq_3_72() -> ClaimRow:
    """Eq. 3.72 / 3.75 (``1 - 1.8 z^-1 + 0.86 z^-2``) is not eq. 2.54's plant (``... + 0.81 z^-2``)."""
    a54 = ArxModel(2, 1, 2, a=(-1.8, 0.81), b=(0.01,), ts_s=SEED_TS_S)
    a72 = ArxModel(2, 1, 2, a=(-1.8, 0.86), b=(0.01,), ts_s=SEED_TS_S)
    p54, p72 = a54.poles, a72.poles
    return ClaimRow(
        "The DMC chapter's plant (eq. 3.72, 3.75) is the identified ARX221 (eq. 2.54)", "eq. 3.72, 3.75, 2.54",
        "a2 0.86 (eq. 3.72, 3.75); a2 0.81 (eq. 2.54)",
        f"a2 0.81: poles {np.round(np.abs(p54), 4).tolist()} (a double pole at 0.9), DC gain {a54.dc_gain:.3f}; "
        f"a2 0.86: poles {np.round(p72, 4).tolist()} (|p| {abs(p72[0]):.4f}), DC gain {a72.dc_gain:.3f}",
        "not reproduced",
        f"the seed's two equations are different plants: 0.01 / (1 - 1.8 + 0.86) = {a72.dc_gain:.3f} against "
        f"0.01 / (1 - 1.8 + 0.81) = {a54.dc_gain:.3f}, oscillatory poles (damping ratio "
        f"{-math.log(abs(p72[0])) / math.hypot(math.log(abs(p72[0])), abs(np.angle(p72[0]))):.2f}) against a "
        "critically damped double pole; eq. 3.74's 0.94 collapses both lags into one.  logtool uses eq. 2.54 "
        "(the identified model) everywhere")


#: Figure 2.13: the first 24 samples (0.01 s) of the identification data, Zref -> Z
FIG_2_13_ZREF = tuple(2.375e-4 * k for k in range(24))
FIG_2_13_Z = (0.0, 3.1606e-08, 1.7387e-06, 7.1961e-06, 1.8073e-05, 3.5666e-05, 6.0995e-05, 9.4776e-05,
              1.3753e-04, 1.8968e-04, 2.5134e-04, 3.2254e-04, 4.0321e-04, 4.9321e-04, 5.9229e-04, 7.0018e-04,
              8.1655e-04, 9.4107e-04, 0.0011, 0.0012, 0.0014, 0.0015, 0.0017, 0.0018)


def table_2_3(max_nfev: int = 2000) -> ClaimRow:
    """Output-error refinement (eq. 2.58) on Figure 2.13's samples, from Table 2.3's initial values (0).

    Table 2.3's "identified" b1 0.01, b2 0 contradicts eq. 2.55 (``B = 0.01
    z^-2``: b1 0, b2 0.01); the refinement runs on ARX221's structure (na 2,
    nb 2, nk 1: both b free) and the row says so.  Refining a model on its own
    simulated output returns the model and proves nothing, so it is not a row.
    """
    u, y = np.asarray(FIG_2_13_ZREF), np.asarray(FIG_2_13_Z)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        zero = ArxModel(2, 2, 1, a=(0.0, 0.0), b=(0.0, 0.0), ts_s=SEED_TS_S)
        from0 = refine_output_error(zero, u, y, offset="model", max_nfev=max_nfev).model
        fromid = refine_output_error(seed_arx(), u, y, offset="model", max_nfev=max_nfev).model
    tol = 0.002
    ok = abs(from0.a[0] + 1.801) <= tol and abs(from0.a[1] - 0.811) <= tol
    return ClaimRow(
        "Output-error optimisation of ARX221 on the identification data", "Table 2.3, eq. 2.58",
        "from 0: a1 -1.801, a2 0.811, b1 0.01, b2 0",
        f"from 0: a1 {from0.a[0]:.3f}, a2 {from0.a[1]:.3f}, b1 {from0.b[0]:.4f}, b2 {from0.b[1]:.4f}; "
        f"from eq. 2.54-2.55: a1 {fromid.a[0]:.3f}, a2 {fromid.a[1]:.3f}", _status(ok),
        f"the only data the seed prints are Figure 2.13's 24 samples (0.23 s of a ramp of 2.4e-4 m a sample, "
        f"the output rising to 1.8 mm); from Table 2.3's initial values (all 0) they give a1 "
        f"{from0.a[0] + 1.801:+.3f}, a2 {from0.a[1] - 0.811:+.3f} from the seed's optimum (tolerance {tol}); "
        f"from the identified model a1 {fromid.a[0] + 1.801:+.3f}, a2 {fromid.a[1] - 0.811:+.3f}.  Table 2.3's "
        "identified b1 0.01, b2 0 contradicts eq. 2.55 (b1 0, b2 0.01)")


def section_3_1_9(n: int = 2000) -> ClaimRow:
    """RLS (eq. 3.32-3.46) from theta(0) = 0, P(0) = rho I on ARX221 excited by white noise.

    The seed's trends: a large rho moves fast from theta(0) (eq. 3.53); a
    smaller lambda reaches the true values quicker (after a change).  Measured
    as the samples until the estimate stays within 1 % (relative 2-norm) of the
    true parameters, from the start and after a change of a1, a2 (the drop-off
    plant, poles z -> z^1.2) half-way.
    """
    from .plants import parameter_change

    before = seed_arx()
    after = parameter_change(before, 0.2, drop=True)
    u = np.random.default_rng(0).normal(0.0, 1.0, n)
    half = n // 2
    y = np.zeros(n)  # at rest: zero inputs and outputs before the first sample
    y[2:half] = _continue(before, u[:half], y[:half], 2)
    y[half:] = _continue(after, u, y, half)  # the after model's recursion on the before model's history
    truth = [np.array([*before.a, *before.b]), np.array([*after.a, *after.b])]

    def settle(lam: float, rho: float) -> tuple[int | None, int | None]:
        est = RecursiveLeastSquares(4, lam=lam, rho=rho)
        err = np.empty(n)
        for k in range(2, n):
            est.update([-y[k - 1], -y[k - 2], u[k - 1], u[k - 2]], y[k])
            th = truth[k >= half]
            err[k] = np.linalg.norm(np.asarray(est.theta) - th) / np.linalg.norm(th)
        return _stays_below(err[2:half], 0.01), _stays_below(err[half:], 0.01)

    res = {(lam, rho): settle(lam, rho) for lam, rho in ((0.98, 1000.0), (0.98, 1.0), (0.95, 1000.0),
                                                         (1.0, 1000.0))}
    r0, r_small, r_fast, r_one = res[(0.98, 1000.0)], res[(0.98, 1.0)], res[(0.95, 1000.0)], res[(1.0, 1000.0)]
    rho_ok = _lt(r0[0], r_small[0])
    lam_ok = _lt(r_fast[1], r0[1]) and _lt(r0[1], r_one[1])
    return ClaimRow(
        "RLS with lambda 0.98, rho 1000 from theta(0) = 0 converges; large rho faster, smaller lambda quicker",
        "section 3.1.9, eq. 3.52-3.53",
        "lambda 0.98, rho 1000; trends of rho and lambda",
        f"samples to 1 %: from 0 {r0[0]} (rho 1: {r_small[0]}); after the change {r0[1]} (lambda 0.95: "
        f"{r_fast[1]}, lambda 1: {r_one[1]})", _status(rho_ok and lam_ok, rho_ok or lam_ok),
        f"ARX221 at 0.01 s driven by unit white noise, noise-free, a1 {before.a[0]:.4f} -> {after.a[0]:.4f} at "
        f"sample {half}; within 1 % of the true parameters for good from sample {r0[0]} (rho 1000) against "
        f"{r_small[0]} (rho 1: {'slower' if rho_ok else 'not slower'}), and {r0[1]} samples after the change "
        f"(lambda 0.98) against {r_fast[1]} (0.95) and {r_one[1]} (1.0, no forgetting; None: never)")


def _continue(model: ArxModel, u: np.ndarray, y: np.ndarray, start: int) -> np.ndarray:
    """``model``'s output from sample ``start`` on, its recursion started from ``y``'s and ``u``'s history."""
    out = y.copy()
    a, b, nk = model.a, model.b, model.nk
    for k in range(start, u.size):
        v = -sum(a[i] * out[k - 1 - i] for i in range(len(a)))
        v += sum(b[j] * u[k - nk - j] for j in range(len(b)) if k - nk - j >= 0)
        out[k] = v
    return out[start:]


def _stays_below(err: np.ndarray, tol: float) -> int | None:
    """First index after which ``err`` stays below ``tol`` (None: it never does)."""
    above = np.flatnonzero(~(err < tol))
    if not above.size:
        return 0
    return None if above[-1] == err.size - 1 else int(above[-1] + 1)


def _lt(a, b) -> bool:
    """``a < b`` with None meaning "never" (larger than any number)."""
    if a is None:
        return False
    return b is None or a < b


# ----------------------------------------------------------------------------- section 3.2.10-3.2.11
def _step_from_rest(ctrl, n: int = 400, plant: ArxModel | None = None) -> np.ndarray:
    """The output of ``ctrl`` on ARX221 (0.01 s, noise-free) for a unit step of the reference at sample 1,
    controller and plant at rest at 0 before it (no move hidden in the reset)."""
    plant = plant or seed_arx()
    r = np.ones(n)
    r[0] = 0.0
    return run_loop(ctrl, plant, r, plant.ts_s, 0.0, divergence_m=1e3).output_m[1:]


def _settle_samples(y: np.ndarray, band: float) -> int | None:
    """Samples after the step from which ``|y - 1| <= band`` for good (None: not within the run)."""
    outside = np.flatnonzero(np.abs(y - 1.0) > band)
    if not outside.size:
        return 0
    return None if outside[-1] == y.size - 1 else int(outside[-1] + 1)


def _dmc(**params):
    return make_controller("dmc", SEED_TS_S, model=seed_arx(), max_correction_m=50.0, **params)


def section_3_2_10(n: int = 400) -> ClaimRow:
    """DMC p 5, c 5, r 0.5, alpha 0.7 on ARX221 at 0.01 s, a unit step from rest: "settles to steady-state
    within 100 samples and gives satisfactory response", judged by the 2 % band and by the seed's
    +/-0.15 m band (the settling time and an overshoot inside the band)."""
    y = _step_from_rest(_dmc(), n)
    ov = 100.0 * max(0.0, float(y.max()) - 1.0)
    s2, s15 = _settle_samples(y, 0.02), _settle_samples(y, BAND_M)
    ok2 = s2 is not None and s2 <= 100 and ov <= 2.0
    ok15 = s15 is not None and s15 <= 100 and ov <= 100.0 * BAND_M
    return ClaimRow(
        "DMC p 5, c 5, r 0.5, alpha 0.7 settles within 100 samples, satisfactorily", "section 3.2.10, Fig. 3.19",
        "< 100 samples, satisfactory", f"{s2} samples (2 % band), {s15} samples (+/-0.15 m band); overshoot "
        f"{ov:.1f} %", _status(ok2 and ok15, ok2 or ok15),
        f"unit step at sample 1 on ARX221 at 0.01 s, no noise, controller and plant at rest at 0 before it: "
        f"inside 2 % for good from sample {s2} ({'<=' if s2 is not None and s2 <= 100 else '>'} 100), inside "
        f"+/-0.15 m from sample {s15}; the peak {float(y.max()):.3f} m is {ov:.1f} % over the set-point "
        f"({'inside' if ov <= 2.0 else 'outside'} the 2 % band, {'inside' if ov <= 15.0 else 'outside'} the "
        "0.15 m one); the seed says neither which band nor what satisfactory means")


def _rise_samples(y: np.ndarray) -> int:
    """10-90 % rise time of a unit step response, in samples."""
    return int(np.argmax(y >= 0.9) - np.argmax(y >= 0.1))


def alpha_trend(n: int = 400) -> ClaimRow:
    """Figure 3.19: alpha 0.2, 0.7, 0.9 (p 5, c 5, r 0.5): a larger alpha a less aggressive, smoother response."""
    alphas = (0.2, 0.7, 0.9)
    ys = {a: _step_from_rest(_dmc(alpha=a), n) for a in alphas}
    ov = {a: 100.0 * max(0.0, float(y.max()) - 1.0) for a, y in ys.items()}
    rise = {a: _rise_samples(y) for a, y in ys.items()}
    move = {a: float(np.max(np.abs(np.diff(y)))) for a, y in ys.items()}
    ov_ok = ov[0.2] >= ov[0.7] >= ov[0.9]
    rise_ok = rise[0.2] <= rise[0.7] <= rise[0.9]
    vals = "; ".join(f"alpha {a}: overshoot {ov[a]:.1f} %, rise {rise[a]} samples, steepest {move[a]:.4f} m/sample"
                     for a in alphas)
    return ClaimRow(
        "A larger aggression factor alpha gives a less aggressive, smoother DMC response", "section 3.2.10, Fig. 3.19",
        "alpha 0.2, 0.7, 0.9 trend; 0.7 chosen", vals, _status(ov_ok and rise_ok, ov_ok or rise_ok),
        f"unit step from rest on ARX221, p 5 c 5 r 0.5: overshoot {'falls' if ov_ok else 'does not fall'} with "
        f"alpha ({ov[0.2]:.1f} / {ov[0.7]:.1f} / {ov[0.9]:.1f} %), the 10-90 % rise "
        f"{'lengthens' if rise_ok else 'does not lengthen'} ({rise[0.2]} / {rise[0.7]} / {rise[0.9]} samples)")


def p65_undershoot(n: int = 400) -> ClaimRow:
    """Figure 3.15-3.16: p 65, c 5, r 0.5, alpha 0.5 undershoots ("non minimum phase"); c 10 improves it."""
    us = {}
    for c in (5, 10):
        y = _step_from_rest(_dmc(p=65, c=c, alpha=0.5), n)
        us[c] = max(0.0, -float(y.min()))
    zeros = np.roots(np.asarray(seed_arx().b, dtype=float)) if len(seed_arx().b) > 1 else np.zeros(0)
    ok = us[5] > 1e-3 and us[10] < us[5]
    return ClaimRow(
        "DMC p 65, c 5 undershoots before rising; c 10 improves it", "section 3.2.10, Fig. 3.15-3.16",
        "undershoot with p 65 c 5, less with c 10",
        f"undershoot {us[5]:.4f} m (c 5), {us[10]:.4f} m (c 10)", _status(ok),
        f"unit step from rest on ARX221, p 65 r 0.5 alpha 0.5: the lowest output is {-us[5]:+.4f} m (c 5) and "
        f"{-us[10]:+.4f} m (c 10).  ARX221 (B = 0.01 z^-2) has no zero "
        f"({'zeros ' + str(np.round(zeros, 3).tolist()) if zeros.size else 'none'}) and so no non-minimum-phase "
        "undershoot, and logtool's DMC does not see the reference before it moves (its trajectory starts at the "
        "measured output, eq. 3.55), so it cannot move before the step either")


def tracking(n: int = 2101) -> list[ClaimRow]:
    """Figures 3.20-3.21: DMC (p 5, c 5, r 0.5, alpha 0.7) tracks a ramp and a sine; against the comparison PID."""
    from ..control.registry import pid_gains

    plant = seed_arx()
    t = np.arange(n) * plant.ts_s
    refs = {"ramp": 0.2 * np.clip(t - 1.0, 0.0, 10.0),
            "sine": np.where(t >= 1.0, 0.5 * np.sin(2 * np.pi * (t - 1.0) / 10.0), 0.0)}
    g = pid_gains("pid", plant)
    rows = []
    for name, r in refs.items():
        rms = {}
        for ctrl in ("dmc", "pid"):
            c = make_controller(ctrl, plant.ts_s, model=plant, **({"kp": g.kp, "ki": g.ki, "kd": g.kd}
                                                                   if ctrl == "pid" else {}))
            y = run_loop(c, plant, r, plant.ts_s, 0.0).output_m
            sel = t >= 1.0
            rms[ctrl] = float(np.sqrt(np.mean((y[sel] - r[sel]) ** 2)))
        ok = rms["dmc"] < rms["pid"]
        fig = "Fig. 3.20" if name == "ramp" else "Fig. 3.21"
        what = "a 0.2 m/s ramp for 10 s, then held" if name == "ramp" else "a 0.5 m sine of period 10 s"
        rows.append(ClaimRow(
            f"DMC tracks a {name} reference with higher quality than PID", f"section 3.2.11, {fig}",
            "higher quality control (qualitative)",
            f"RMS error DMC {rms['dmc']:.4f} m, PID {rms['pid']:.4f} m", _status(ok),
            f"{what} on ARX221 at 0.01 s, no noise, over the 20 s from its start: DMC's RMS tracking error "
            f"{rms['dmc']:.4f} m {'<' if ok else '>='} the comparison PID's {rms['pid']:.4f} m ({g.source})"))
    return rows


def mrac_c_tuning(n: int = 600) -> ClaimRow:
    """Section 4.1.2 (Figures 4.10-4.11): a larger C (``gamma``) adapts more aggressively and oscillates when
    too high; C 0.1 chosen."""
    cs = (0.01, 0.1, 1.0, 10.0)
    ov, osc = {}, {}
    for c in cs:
        y = _step_from_rest(make_controller("mrac", SEED_TS_S, model=seed_arx(), gamma=c, max_correction_m=50.0), n)
        ov[c] = 100.0 * max(0.0, float(y.max()) - 1.0)
        e = y - 1.0
        first = int(np.argmax(e >= -0.02))
        s = np.sign(e[first:][np.abs(e[first:]) > 0.02])
        osc[c] = int(np.count_nonzero(np.diff(s)))  # crossings of the 2 % band's edges after the rise
    ov_ok = all(ov[a] <= ov[b] + 1e-9 for a, b in zip(cs, cs[1:]))
    osc_ok = osc[cs[-1]] > osc[0.1]
    vals = "; ".join(f"C {c:g}: overshoot {ov[c]:.1f} %, {osc[c]} swings past 2 %" for c in cs)
    return ClaimRow(
        "MRAC: a larger C adapts more aggressively and oscillates when too high (C 0.1 used)",
        "section 4.1.2, Fig. 4.10-4.11", "C 0.1; oscillation as C grows", vals, _status(ov_ok and osc_ok, ov_ok or osc_ok),
        f"unit step from rest on ARX221 at 0.01 s, no noise, logtool's MRAC (normalised MIT rule, C per reference-"
        f"model time constant, dead zone 0.05 m): overshoot {'grows' if ov_ok else 'does not grow'} with C "
        f"({' / '.join(f'{ov[c]:.1f}' for c in cs)} %), swings past the 2 % band {osc[0.1]} at C 0.1 and "
        f"{osc[cs[-1]]} at C {cs[-1]:g}")


# ----------------------------------------------------------------------------- section 4.1.4: the replays
#: section 4.1.4's plants, load scenarios, sample times (0.01 s the seed's identification, 0.025 s the
#: seed's Simulink runs, section 4.1.5) and PID baselines (the SIMC-tuned comparison PID, the seed's own
#: tuner Ziegler-Nichols, Table 2.1's gains); ``pid-flown`` needs a flown log: not for the seed plants
PLANTS = ("seed-arx", "seed-foptd")
LOAD_SCENARIOS = ("input-step", "output-step", "parameter-change")
SAMPLE_TIMES = (0.01, 0.025)
BASELINES = {"pid": ("pid", {}), "pid-zn": ("pid", {"tuning": "ziegler-nichols"}),
             "pid-table-2.1": ("pid-table-2.1", {})}
#: the seeds of the noise (and of ADMC's perturbation) over which each row is taken
SEEDS = (0, 1, 2)
#: the seed's heavier load (section 4.5) and its lighter one (Figure 4.48)
LOAD_KG = 0.4
LIGHT_LOAD_KG = 0.3
SHARED = ("autopilot", "dmc", "admc", "admc-smooth")


def _replay_set(plant: str, ts: float, scenario: str, load: float, seed: int, rcfg, baselines) -> list[dict]:
    """One seed's records of ``plant`` at ``ts`` in ``scenario``: the shared controllers once, then each
    baseline PID with an MRAC adapting that baseline's gains (``baseline`` names it in each record)."""
    from ..control.registry import pid_gains
    from .run import plant_models, replay

    models = plant_models(plant, ts)
    cfg = dataclasses.replace(rcfg, seed=seed)
    recs, _ = replay(models, list(SHARED), scenario, load, params={"admc": {"excitation_seed": seed},
                                                                    "admc-smooth": {"excitation_seed": seed}},
                     rcfg=cfg)
    recs = [r.with_labels(baseline=None) for r in recs]
    for label in baselines:
        row, extra = BASELINES[label]
        g = pid_gains(row, models.nominal, dict(extra))
        brecs, _ = replay(models, [row, "mrac"], scenario, load,
                          params={row: dict(extra), "mrac": {"kp": g.kp, "ki": g.ki, "kd": g.kd}}, rcfg=cfg)
        recs += [r.with_labels(baseline=label) for r in brecs]
    return [r.with_labels(seed=seed) for r in recs]


def ordering_runs(rcfg=None, seeds=SEEDS, sample_times=SAMPLE_TIMES) -> tuple[list[ClaimRow], list[dict]]:
    """Section 4.1.4 on both seed plants, each load scenario (drop-off), sample time and PID baseline, over
    ``seeds``; returns the rows and every record (``baseline``, ``seed`` added).

    The same replay as ``logtool evaluate --plant P --plant-ts T --scenario S --load 0.4 --controllers
    autopilot,B,mrac,dmc,admc,admc-smooth`` with MRAC adapting the baseline's gains and ``replay.seed``
    (and ADMC's ``excitation_seed``) each of ``seeds``.
    """
    from .scenarios import ReplayConfig

    rcfg = rcfg or ReplayConfig()
    rows, records = [], []
    for plant in PLANTS:
        for ts in sample_times:
            for scenario in LOAD_SCENARIOS:
                recs = [r for seed in seeds for r in _replay_set(plant, ts, scenario, LOAD_KG, seed, rcfg, BASELINES)]
                records += recs
                for label in BASELINES:
                    rows.append(ordering_row(plant, scenario, ts, label, _by_controller(recs, label)))
    return rows, records


def feedforward_runs(rcfg=None, seeds=SEEDS, sample_times=SAMPLE_TIMES) -> tuple[list[ClaimRow], list[dict]]:
    """Section 4.1.4's input step with the release fed forward (``replay.measured_disturbance``: DMC, ADMC
    and smoothed ADMC take the load's step as a measured disturbance, eq. 3.87 with ``s^d`` the plant's step
    response): the disturbance-model reading with ``k`` known exactly at the release, the best the
    supervisor's mechanism could do.  It is also the estimator that does see the load in noise: the release
    read off the flight's own channels (the gripper is commanded by the flight controller, its PWM channel
    is in the log, :mod:`logtool.events`), detection delay 0 and no false alarm by construction, the
    noise not entering it.  The SIMC PID baseline.  Records carry ``fed_forward`` True."""
    from .scenarios import ReplayConfig

    cfg = dataclasses.replace(rcfg or ReplayConfig(), measured_disturbance=True)
    rows, records = [], []
    for plant in PLANTS:
        for ts in sample_times:
            recs = [r for seed in seeds for r in _replay_set(plant, ts, "input-step", LOAD_KG, seed, cfg, ("pid",))]
            recs = [r.with_labels(fed_forward=True) for r in recs]
            records += recs
            row = ordering_row(plant, "input-step", ts, "pid", _by_controller(recs, "pid"))
            rows.append(dataclasses.replace(row, claim=row.claim[:-1] + ", release fed forward)",
                                            why=row.why + "; DMC and ADMC feed the known release forward (eq. 3.87)"))
    return rows, records


def _by_controller(recs: list[dict], baseline: str) -> dict:
    """``{controller: [record per seed]}`` with the baseline's PID as ``pid`` and its MRAC as ``mrac``."""
    by: dict = {}
    for r in recs:
        if r["baseline"] is None:
            by.setdefault(r["controller"], []).append(r)
        elif r["baseline"] == baseline:
            by.setdefault("mrac" if r["controller"] == "mrac" else "pid", []).append(r)
    return by


@dataclass(frozen=True)
class _Stat:
    """One controller's index over seeds: the mean of the measured values, the spread of the noise-free ones."""

    mean: float | None
    spread: float
    unstable: int

    @classmethod
    def of(cls, recs: list[dict], key: str, nf_key: str) -> "_Stat":
        bad = sum(1 for r in recs if not r.get("stable", True) or r.get(key) is None)
        vals = [r[key] for r in recs if r.get("stable", True) and r.get(key) is not None]
        nf = [r[nf_key] for r in recs if r.get("stable", True) and r.get(nf_key) is not None]
        mean = float(np.mean(vals)) if vals and not bad else None
        return cls(mean, float(np.ptp(nf)) if len(nf) > 1 else 0.0, bad)


def _rel(a: _Stat, b: _Stat, tol: float) -> str:
    """``<``, ``>`` beyond ``tol``, ``~`` (a tie) within it, ``?`` when either is unstable."""
    if a.mean is None or b.mean is None:
        return "?"
    return "<" if b.mean - a.mean > tol else (">" if a.mean - b.mean > tol else "~")


def _order(stats: dict, tol: float) -> tuple[bool, str]:
    """Whether ADMC < MRAC < PID (each beyond ``tol``) and the relations in words."""
    r1, r2 = _rel(stats["admc"], stats["mrac"], tol), _rel(stats["mrac"], stats["pid"], tol)
    return r1 == "<" and r2 == "<", f"ADMC {r1} MRAC {r2} PID"


def _tolerances(by: dict, ts: float) -> tuple[float, float]:
    """The ties' tolerance: the largest spread over seeds of the noise-free E_M / T_C of ADMC, MRAC and PID
    (at least 1 mm, and one sample for T_C)."""
    em = max([_Stat.of(by[k], "max_error_m", "max_error_noise_free_m").spread for k in ("admc", "mrac", "pid")]
             + [1e-3])
    tc = max([_Stat.of(by[k], "compensation_time_s", "compensation_time_noise_free_s").spread
              for k in ("admc", "mrac", "pid")] + [ts])
    return em, tc


def ordering_row(plant: str, scenario: str, ts: float, baseline: str, by: dict) -> ClaimRow:
    """One section 4.1.4 row from ``{controller: [record per seed]}`` (``pid``: the baseline's records)."""
    tol_em, tol_tc = _tolerances(by, ts)
    em = {k: _Stat.of(v, "max_error_m", "max_error_noise_free_m") for k, v in by.items()}
    tc = {k: _Stat.of(v, "compensation_time_s", "compensation_time_noise_free_s") for k, v in by.items()}
    em_ok, em_words = _order(em, tol_em)
    tc_ok, tc_words = _order(tc, tol_tc)
    n = len(by["admc"])
    vals = "; ".join(f"{baseline if k == 'pid' else k} E_M {_fmt(em[k].mean)} m, T_C {_fmt(tc[k].mean, nd=2)} s"
                     + (f" ({em[k].unstable} of {n} unstable)" if em[k].unstable else "") for k in by)
    unstable = [k for k in ("admc", "mrac", "pid") if em[k].unstable]
    why = (f"means over {n} seeds of the measured indices; ties within the noise-free spread over the seeds "
           f"(E_M {tol_em:.4f} m, T_C {tol_tc:.3f} s): E_M {em_words} ({_fmt(em['admc'].mean)} / "
           f"{_fmt(em['mrac'].mean)} / {_fmt(em['pid'].mean)} m), T_C {tc_words} ({_fmt(tc['admc'].mean, nd=2)} / "
           f"{_fmt(tc['mrac'].mean, nd=2)} / {_fmt(tc['pid'].mean, nd=2)} s)")
    if unstable:
        why += "; unstable: " + ", ".join(f"{baseline if k == 'pid' else k} in {em[k].unstable} of {n} seeds "
                                          f"({_reason(by[k])})" for k in unstable) + ", so no order"
    return ClaimRow(
        f"ADMC < MRAC < PID in E_M and T_C ({plant}, {scenario}, {ts:g} s, PID {baseline})", "section 4.1.4",
        "E_M ADMC < MRAC < PID; T_C ADMC < MRAC < PID", vals, _status(em_ok and tc_ok, em_ok or tc_ok), why)


def _reason(recs: list[dict]) -> str:
    r = next(x for x in recs if not x.get("stable", True) or x.get("max_error_m") is None)
    at = r.get("unstable_at_s")
    return (r.get("unstable_reason") or "unstable") + (f" from {at:.2f} s" if isinstance(at, (int, float)) else "")


def section_4_1_3(records: list[dict], plant: str) -> ClaimRow:
    """Section 4.1.3: under a change in sensor output ADMC and MRAC compensate equally, PID takes slightly
    longer; from the output-step replays at 0.01 s (the SIMC-tuned PID)."""
    recs = [r for r in records if r["plant"] == plant and r["scenario"] == "output-step" and r["ts_s"] == 0.01]
    by = _by_controller(recs, "pid")
    _, tol = _tolerances(by, 0.01)
    tc = {k: _Stat.of(by[k], "compensation_time_s", "compensation_time_noise_free_s") for k in ("admc", "mrac", "pid")}
    eq = _rel(tc["admc"], tc["mrac"], tol) == "~"
    slower = _rel(tc["pid"], tc["admc"], tol) == ">" and _rel(tc["pid"], tc["mrac"], tol) == ">"
    return ClaimRow(
        f"ADMC and MRAC compensate a sensor-output step equally, PID slightly slower ({plant})",
        "section 4.1.3, Fig. 4.12-4.14", "T_C ADMC ~ MRAC < PID",
        f"T_C ADMC {_fmt(tc['admc'].mean, nd=2)} s, MRAC {_fmt(tc['mrac'].mean, nd=2)} s, PID "
        f"{_fmt(tc['pid'].mean, nd=2)} s", _status(eq and slower, eq or slower),
        f"output step of the 0.4-kg size at 0.01 s, {len(by['admc'])} seeds, tie within {tol:.3f} s (the "
        f"noise-free spread): ADMC {_rel(tc['admc'], tc['mrac'], tol)} MRAC, PID "
        f"{_rel(tc['pid'], tc['admc'], tol)} ADMC and {_rel(tc['pid'], tc['mrac'], tol)} MRAC (drop-off only; "
        "the seed's runs are a pick-and-place)")


def table_4_3_row(records: list[dict], plant: str) -> ClaimRow:
    """Table 4.3 / section 4.4.2: the smoothed ADMC has the smallest E_M, E_SS and T_C; from the drop-off
    as a force (input step, 0.4 kg, 0.01 s) against the SIMC PID, MRAC and ADMC."""
    recs = [r for r in records if r["plant"] == plant and r["scenario"] == "input-step" and r["ts_s"] == 0.01
            and r.get("load_kg") == LOAD_KG]
    by = _by_controller(recs, "pid")
    tol_em, tol_tc = _tolerances(by, 0.01)
    keys = (("max_error_m", "max_error_noise_free_m", tol_em, "E_M", "m"),
            ("steady_state_error_m", "steady_state_error_noise_free_m", tol_em, "E_SS", "m"),
            ("compensation_time_s", "compensation_time_noise_free_s", tol_tc, "T_C", "s"))
    held, parts = [], []
    for key, nf, tol, label, unit in keys:
        st = {k: _Stat.of(by[k], key, nf) for k in ("pid", "mrac", "admc", "admc-smooth")}
        best = all(_rel(st["admc-smooth"], st[k], tol) in ("<", "~") for k in ("pid", "mrac", "admc"))
        held.append(best)
        parts.append(f"{label} " + " / ".join(f"{k} {_fmt(st[k].mean, nd=3)}" for k in st) + f" {unit}"
                     + (" (smoothed ADMC best or tied)" if best else " (smoothed ADMC not best)"))
    return ClaimRow(
        f"Smoothed ADMC has the smallest maximum error, steady-state error and compensation time ({plant})",
        "Table 4.3, section 4.4.2", "smooth ADMC 0.2 m / <0.1 m / <0.5 s (0.4 kg) against 0.8-1.35 m",
        "; ".join(parts), _status(all(held), any(held)),
        f"the drop-off as the seed's force (input step, 0.4 kg) on {plant} at 0.01 s, {len(by['admc'])} seeds, "
        f"ties within E_M {tol_em:.4f} m, T_C {tol_tc:.3f} s: " + "; ".join(parts)
        + ".  The seed's Table 4.3 is of flights; these are replays on its plant")


def figure_4_48(records: list[dict], plant: str) -> ClaimRow:
    """Figure 4.48: the difference of E_SS between 0.3 and 0.4 kg is most pronounced for the standard ADMC."""
    diff, n = {}, 0
    for k in ("pid", "mrac", "admc", "admc-smooth"):
        m = {}
        for load in (LIGHT_LOAD_KG, LOAD_KG):
            recs = [r for r in records if r["plant"] == plant and r["scenario"] == "input-step" and r["ts_s"] == 0.01
                    and r.get("load_kg") == load]
            by = _by_controller(recs, "pid")[k]
            n = len(by)
            m[load] = _Stat.of(by, "steady_state_error_m", "steady_state_error_noise_free_m")
        diff[k] = (None if m[LOAD_KG].mean is None or m[LIGHT_LOAD_KG].mean is None
                   else abs(m[LOAD_KG].mean - m[LIGHT_LOAD_KG].mean))
    tol = 1e-3
    ok = diff["admc"] is not None and all(diff[k] is not None and diff["admc"] - diff[k] > tol
                                          for k in ("pid", "mrac", "admc-smooth"))
    vals = ", ".join(f"{k} {_fmt(v, ' m', 4)}" for k, v in diff.items())
    return ClaimRow(
        f"The 0.3 / 0.4 kg difference of E_SS is most pronounced for the standard ADMC ({plant})",
        "Fig. 4.48, section 4.5.6", "largest for ADMC-1 (standard)", f"|E_SS(0.4) - E_SS(0.3)|: {vals}", _status(ok),
        f"means over {n} seeds of the measured E_SS, input step of 0.3 and 0.4 kg on {plant} at 0.01 s: "
        f"{vals} (a difference counts beyond 1 mm); every controller here has integral action, so E_SS is the "
        "noise's mean over the last 2 s")


def light_load_runs(rcfg=None, seeds=SEEDS) -> list[dict]:
    """The 0.3-kg input-step replays at 0.01 s (Figure 4.48's lighter load), SIMC PID baseline."""
    from .scenarios import ReplayConfig

    rcfg = rcfg or ReplayConfig()
    return [r for plant in PLANTS for seed in seeds
            for r in _replay_set(plant, 0.01, "input-step", LIGHT_LOAD_KG, seed, rcfg, ("pid",))]


# ----------------------------------------------------------------------------- noise (section 5.1, the supervisor)
def _hover(ctrl, plant: ArxModel, noise_m: float, seed: int, n: int, **kw):
    nz = np.random.default_rng(seed).normal(0.0, noise_m, n) if noise_m > 0 else None
    return run_loop(ctrl, plant, np.full(n, 2.0), plant.ts_s, 2.0, noise=nz, **kw)


def noise_sensitivity(seeds=SEEDS, n: int = 2000, noise_m: float = 0.02) -> list[ClaimRow]:
    """Section 5.1: "ADMC, because it is non-parametric, is less sensitive to noise compared to the standard
    PID".  In hover with white measurement noise, the altitude the noise makes the vehicle wander (RMS of
    the true altitude from the set-point over the last 10 s) and the command's activity (RMS move)."""
    from ..control.registry import pid_gains

    rows = []
    for name in PLANTS:
        plant = seed_plant(name)
        g = pid_gains("pid", plant)
        out = {}
        for ctrl in ("pid", "dmc", "admc"):
            w, m = [], []
            for seed in seeds:
                extra = {"kp": g.kp, "ki": g.ki, "kd": g.kd} if ctrl == "pid" else (
                    {"excitation_seed": seed} if ctrl == "admc" else {})
                if ctrl != "pid":
                    from .run import seed_horizon_check

                    ok, _ = seed_horizon_check(ctrl, {}, plant)
                    if not ok:
                        extra["p"] = dmc_tuning(SEED_FOPTD["K"], SEED_FOPTD["tau_s"], SEED_FOPTD["delay_s"],
                                                plant.ts_s).p
                res = _hover(make_controller(ctrl, plant.ts_s, model=plant, **extra), plant, noise_m, seed, n)
                tail = res.output_m[n // 2:] - 2.0
                w.append(float(np.sqrt(np.mean(tail ** 2))))
                m.append(float(np.sqrt(np.mean(np.diff(res.command_m[n // 2:]) ** 2))))
            out[ctrl] = (float(np.mean(w)), float(np.ptp(w)), float(np.mean(m)))
        tol = max(out["pid"][1], out["admc"][1], 1e-4)
        ok = out["pid"][0] - out["admc"][0] > tol
        rows.append(ClaimRow(
            f"ADMC is less sensitive to measurement noise than PID ({name})", "section 5.1",
            "ADMC less sensitive than PID (qualitative)",
            "; ".join(f"{k}: wander {v[0]:.4f} m RMS, command moves {v[2]:.4f} m RMS" for k, v in out.items()),
            _status(ok),
            f"hover at 2 m with {noise_m:g} m white measurement noise on {name} at 0.01 s, {len(seeds)} seeds: the "
            f"true altitude wanders {out['admc'][0]:.4f} m RMS under ADMC (with its Figure 3.4 perturbation) "
            f"against {out['pid'][0]:.4f} m under the SIMC PID (tie within {tol:.4f} m, the spread over seeds); "
            f"DMC without the perturbation {out['dmc'][0]:.4f} m"))
    return rows


def _detection(noise_m: float, seed: int, n_hover: int = 4000, n_change: int = 3000) -> tuple:
    """ADMC (disturbance mechanism, the map calibrated on the drop-off) on seed-arx: the false-alarm share in
    a hover without change, and the first sample after a combined drop-off at which k has the right sign."""
    from .plants import SEED_MASS_KG, parameter_change, seed_stiffness_s2
    from .scenarios import LoadSizing, release_disturbance_m

    heavy = seed_arx()
    light = parameter_change(heavy, 0.2, drop=True)
    rel = release_disturbance_m(LOAD_KG, LoadSizing(SEED_MASS_KG, seed_stiffness_s2(), "the seed's vehicle"))
    c = make_controller("admc", SEED_TS_S, model=heavy, excitation_seed=seed)
    c.calibrate(heavy, light, rel)
    _hover(c, heavy, noise_m, seed + 100, n_hover)
    k = np.asarray(c.k_trace)[c._warmup:]
    false = float(np.mean(k != 0.0))
    c2 = make_controller("admc", SEED_TS_S, model=heavy, excitation_seed=seed)
    c2.calibrate(heavy, light, rel)
    change = 1000
    d = np.zeros(n_change)
    d[change:] = rel
    _hover(c2, heavy, noise_m, seed + 200, n_change, disturbance_m=d, switches=[(change, light)])
    k2 = np.asarray(c2.k_trace)
    right = np.flatnonzero(k2[change:] > 0.0)
    wrong = bool(np.any(k2[change:] < 0.0))
    return false, (int(right[0]) if right.size else None), wrong, float(k2[-1])


def supervisor_detection(noise_levels=(0.0, 0.001, 0.005, 0.02), seeds=SEEDS) -> ClaimRow:
    """Whether the seed's estimator (equation-error RLS, lambda 0.98) lets the supervisor see the load: its
    detection delay after a combined drop-off and its false-alarm rate in hover, over seeds, by noise level."""
    parts, usable = [], []
    for nm in noise_levels:
        res = [_detection(nm, s) for s in seeds]
        false = float(np.mean([r[0] for r in res]))
        delays = [r[1] for r in res]
        found = [d for d in delays if d is not None]
        wrong = sum(r[2] for r in res)
        k_end = [r[3] for r in res]
        usable.append(bool(found) and len(found) == len(res) and false < 0.01)
        parts.append(f"noise {nm:g} m: false alarms {100 * false:.1f} % of the hover, right-signed k after "
                     + (f"{np.mean(found) * SEED_TS_S:.2f} s" if found else "never")
                     + f" ({len(found)} of {len(res)} seeds), wrong-signed k first in {wrong} of {len(res)}, final k "
                     + "/".join(f"{v:+.2f}" for v in k_end) + " m")
    ok = all(usable)
    return ClaimRow(
        "The RLS supervisor sees the load (drop-off) without false alarms in hover", "sections 3.3, 4.1.1",
        "the estimator's a1 tells a drop-off from a pick-up (Figure 4.2)", "; ".join(parts),
        _status(ok, any(usable)),
        f"seed-arx at 0.01 s, ADMC's disturbance mechanism with the map calibrated on the drop-off (+0.481 m "
        f"over a1 -1.8 -> -1.7625), {len(seeds)} seeds; false alarm: k != 0 in a 40-s hover after the warm-up; "
        "detection: the first sample after the combined drop-off (dynamics and force) with k > 0 (the force "
        "first drives the RLS a1 the wrong way, hence the wrong-signed k).  The supervisor is usable (every seed "
        "detects, false alarms under 1 %) at noise " + (", ".join(f"{nm:g} m" for nm, u in zip(noise_levels, usable)
                                                              if u) or "none")
        + "; the release read off the flight's own channels (the gripper command) sees it at once and in any "
        "noise: the rows 'release fed forward' are that estimator's replays")


# ----------------------------------------------------------------------------- Table 4.4 and Figure 4.2
def table_4_4(records: list[dict], timing: bool) -> ClaimRow:
    """ADMC/PID median step time over the replay records (only when ``timing``): not comparable."""
    seed = "420 / 110 us = 3.8 (C on a Raspberry Pi)"
    if not timing:
        return ClaimRow("ADMC costs about 4x a PID step", "Table 4.4", seed, "not measured", "not comparable",
                        "a timing: measured by `logtool reproduce` on the machine at hand, left out of "
                        "committed reports and of the tests; the seed's 420 / 110 us = 3.8 is C on a Raspberry "
                        "Pi, logtool's would be Python on this machine")
    med = {}
    for name in ("admc", "pid"):
        v = [r["step_time_us"] for r in records if r.get("controller") == name and r.get("step_time_us")]
        med[name] = float(np.median(v)) if v else None
    if not med["admc"] or not med["pid"]:
        return ClaimRow("ADMC costs about 4x a PID step", "Table 4.4", seed, "n/a", "not comparable",
                        "no step times in the replay records")
    ratio = med["admc"] / med["pid"]
    return ClaimRow(
        "ADMC costs about 4x a PID step", "Table 4.4", seed,
        f"{med['admc']:.1f} / {med['pid']:.1f} us = {ratio:.1f}", "not comparable",
        f"median time of one controller step in the replays: ratio {ratio:.1f} against the seed's 3.8, but "
        "Python on this machine against C on a Raspberry Pi, a different language and hardware: the ratio is "
        "shown, not judged")


def figure_4_2(rcfg=None) -> dict:
    """ADMC's ``k(t)`` and RLS ``a1(t)`` on the seed ARX's parameter change, noise-free and with the
    replay's default noise (the panels of :func:`logtool.report.figures.supervisor_trajectories`)."""
    from .plants import SEED_A_CHANGE, parameter_change
    from .run import plant_models, replay
    from .scenarios import ReplayConfig

    rcfg = rcfg or ReplayConfig()
    models = plant_models("seed-arx")
    base = seed_plant("seed-arx")
    after = parameter_change(base, SEED_A_CHANGE, drop=True)
    panels = []
    for noise in (0.0, None):
        cfg = dataclasses.replace(rcfg, noise_m=noise)
        recs, traces = replay(models, ["admc"], "parameter-change", LOAD_KG, rcfg=cfg)
        tr = traces[0]
        label = "no noise (the seed's simulation)" if noise == 0.0 else \
            f"noise {recs[0]['note'].split('noise ')[1].split(';')[0]}"
        panels.append({"label": label, "t_s": tr["t_s"], "k": tr["k"], "a1_hat": tr["a1_hat"],
                       "a1_true": [float(base.a[0]), float(after.a[0])]})
    return {"change_t_s": float(rcfg.pre_s), "panels": panels,
            "title": "ADMC on seed-arx, parameter change (drop-off): RLS a1 and supervisor k",
            "caption": ("Figure 4.2 reproduced: the seed plant's poles move z -> z^1.2 at the change (a1 "
                        f"{base.a[0]:.4f} -> {after.a[0]:.4f}) with the release's force (the combined load); the "
                        "RLS (lambda 0.98, rho 1000, theta(0) = 0, with the Figure 3.4 perturbation) and the "
                        "supervisor's k, the scale of the disturbance step response (section 4.1.1, m of command "
                        "offset; 0 before a change).  Evaluating ADMC on the seed-arx plant in the "
                        "parameter-change scenario gives the same run.")}


def run_reproduction(timing: bool = True, seeds=None) -> Reproduction:
    """Every row, in the order of the module docstring, and the Figure 4.2 traces (``seeds``: :data:`SEEDS`
    when None)."""
    from .scenarios import ReplayConfig

    seeds = tuple(SEEDS if seeds is None else seeds)

    rows = [table_3_1(), eq_3_110(), eq_3_72(), table_2_3(), section_3_1_9(), section_3_2_10(), alpha_trend(),
            p65_undershoot(), *tracking(), mrac_c_tuning()]
    rcfg = ReplayConfig(timing=timing)
    orow, records = ordering_runs(rcfg, seeds)
    frow, frecs = feedforward_runs(rcfg, seeds)
    records += light_load_runs(rcfg, seeds)
    rows += orow + frow
    rows += [section_4_1_3(records, p) for p in PLANTS]
    rows += [table_4_3_row(records, p) for p in PLANTS]
    rows += [figure_4_48(records, p) for p in PLANTS]
    records += frecs  # after the rows above, which read the runs without the feed-forward
    rows += noise_sensitivity(seeds)
    rows.append(supervisor_detection(seeds=seeds))
    rows.append(table_4_4(records, timing))
    if not timing:  # a timing: not in files that are committed or compared
        records = [dataclasses.replace(r, step_time_us=None) for r in records]
    return Reproduction(tuple(rows), tuple(records), figure_4_2())
