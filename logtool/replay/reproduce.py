"""The dissertation's checkable claims beside logtool's values (``logtool reproduce``).

Each :class:`ClaimRow` puts one claim of the seed beside what logtool
computes with the seed's own parameters, a status (``reproduced``, ``partly``,
``not reproduced``) and the reason in numbers.  Nothing is tuned to reach the
seed: where it gives a parameter it is used, elsewhere the documented
defaults of :mod:`logtool.control.config` and :mod:`logtool.replay`.

Rows (see the functions of the same names):

* :func:`table_3_1`: eq. 3.103-3.106 on eq. 3.107 at T = 0.01 s -> p 78, c 5.
* :func:`eq_3_110`: the two-point FOPTD (eq. 3.108-3.109) of the ARX221's
  step response at its 0.01 s -> tau 0.142 s, delay 0.063 s (the seed reads
  t1 0.12 s and t2 0.22 s off its plot: one sample is the tolerance).
* :func:`table_2_3`: output-error refinement of ARX221 (a1 -1.801, a2 0.811):
  on the 24 samples the seed prints (Figure 2.13) and on the ARX221's own
  step response, the only stated equivalent of the section 2.2 data.
* :func:`section_3_2_10`: DMC p 5, c 5, r 0.5, alpha 0.7 on ARX221 at 0.01 s
  settles a unit step within 100 samples (2 % band).
* :func:`ordering_rows`: section 4.1.4's ordering of the maximum error
  (ADMC < MRAC < PID) and of the compensation time (ADMC < MRAC < PID), for
  each load scenario and PID baseline on both seed plants, from the same
  replay as ``logtool evaluate --plant ...``.
* :func:`table_4_4`: the ADMC/PID ratio of the time per controller step
  (420/110 us = 3.8).  It is a timing: measured only when asked
  (``timing=True``), never asserted by the tests, never in committed reports.

:func:`figure_4_2` gives the supervisor's ``k(t)`` and the RLS ``a1(t)``
across a parameter change of the seed plant (Figure 4.2), for the report.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..control.registry import make_controller
from ..formats import reproduce as reproduce_format
from ..metrics import compute_indices
from ..sysid.arx import ArxModel, refine_output_error
from ..sysid.foptd import crossing_times, dmc_tuning, foptd_from_arx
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
    """The rows, the replay records behind the ordering rows and the Figure 4.2 traces."""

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


# ----------------------------------------------------------------------------- rows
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


#: Figure 2.13: the first 24 samples (0.01 s) of the identification data, Zref -> Z
FIG_2_13_ZREF = tuple(2.375e-4 * k for k in range(24))
FIG_2_13_Z = (0.0, 3.1606e-08, 1.7387e-06, 7.1961e-06, 1.8073e-05, 3.5666e-05, 6.0995e-05, 9.4776e-05,
              1.3753e-04, 1.8968e-04, 2.5134e-04, 3.2254e-04, 4.0321e-04, 4.9321e-04, 5.9229e-04, 7.0018e-04,
              8.1655e-04, 9.4107e-04, 0.0011, 0.0012, 0.0014, 0.0015, 0.0017, 0.0018)


def table_2_3() -> ClaimRow:
    """Output-error refinement of ARX221 (Table 2.3), tolerance 0.002 on a1 and a2."""
    plant = seed_arx()
    fig = refine_output_error(plant, np.asarray(FIG_2_13_ZREF), np.asarray(FIG_2_13_Z), offset="model").model
    u = np.ones(300)
    u[0] = 0.0
    y = plant.simulate(u, y0=0.0)
    own = refine_output_error(plant, u, y, offset="model").model
    tol = 0.002
    fig_ok = abs(fig.a[0] + 1.801) <= tol and abs(fig.a[1] - 0.811) <= tol
    own_ok = abs(own.a[0] + 1.801) <= tol and abs(own.a[1] - 0.811) <= tol
    return ClaimRow(
        "Output-error optimisation of the identified ARX221", "Table 2.3, eq. 2.58",
        "a1 -1.801, a2 0.811 (from -1.8, 0.81)",
        f"Fig. 2.13 data: a1 {fig.a[0]:.3f}, a2 {fig.a[1]:.3f}; ARX221 step response: a1 {own.a[0]:.3f}, "
        f"a2 {own.a[1]:.3f}", _status(fig_ok, own_ok),
        f"the 24 printed samples (0.23 s of a slow ramp) move a1 by {fig.a[0] + 1.801:+.3f}, a2 by "
        f"{fig.a[1] - 0.811:+.3f}; on ARX221's own step response (the only stated equivalent of the "
        f"section 2.2 data) the refinement stays at the identified values, {own.a[0] + 1.801:+.3f} / "
        f"{own.a[1] - 0.811:+.3f} from the seed's (tolerance {tol})")


def section_3_2_10(n: int = 300) -> ClaimRow:
    """DMC p 5, c 5, r 0.5, alpha 0.7 on ARX221 at 0.01 s: a unit step settles within 100 samples (2 %)."""
    plant = seed_arx()
    c = make_controller("dmc", plant.ts_s, model=plant, max_correction_m=50.0)
    r = np.ones(n)
    res = run_loop(c, plant, r, plant.ts_s, 0.0, divergence_m=1e3)
    err = np.abs(res.output_m - 1.0)
    outside = np.flatnonzero(err > 0.02)
    settle = int(outside[-1] + 1) if outside.size else 0
    ix = compute_indices(res.t_s, res.output_m, 1.0, t0_s=0.0, band_m=0.15)
    band15 = int(round(ix.compensation_time_s / plant.ts_s)) if ix.settled else None
    ok = settle <= 100
    part = band15 is not None and band15 <= 100
    return ClaimRow(
        "DMC p 5, c 5, r 0.5, alpha 0.7 settles within 100 samples", "section 3.2.10",
        "< 100 samples", f"{settle} samples (2 % band); {band15} samples (+/-0.15 m band)", _status(ok, part),
        f"unit step on ARX221 at 0.01 s, no noise: inside the seed's +/-0.15 m compensation band from sample "
        f"{band15}, inside 2 % from sample {settle} ({'<=' if ok else '>'} 100); the seed does not say which band")


# ----------------------------------------------------------------------------- section 4.1.4
def _ordering_status(em: dict, tc: dict) -> tuple[str, str]:
    def lt(d, a, b):
        return d.get(a) is not None and d.get(b) is not None and d[a] < d[b]

    em_ok = lt(em, "admc", "mrac") and lt(em, "mrac", "pid")
    tc_ok = lt(tc, "admc", "mrac") and lt(tc, "mrac", "pid")
    return _status(em_ok and tc_ok, em_ok or tc_ok), ("E_M order " + ("holds" if em_ok else "does not hold")
                                                      + ", T_C order " + ("holds" if tc_ok else "does not hold"))


def _fmt(v, unit="") -> str:
    return "n/a" if v is None else f"{v:.3f}{unit}"


def ordering_row(plant_name: str, scenario: str, baseline: str, by: dict, noise_m: float) -> ClaimRow:
    """One section 4.1.4 row from the replay records ``{"autopilot", "pid", "mrac", ...: record}``
    (``"pid"``: the baseline's record)."""
    em = {k: by[k].get("max_error_m") if by[k].get("stable", True) else None for k in by}
    tc = {k: by[k].get("compensation_time_s") if by[k].get("stable", True) else None for k in by}
    status, why = _ordering_status(em, tc)
    trio = [em[k] for k in ("admc", "mrac", "pid") if em.get(k) is not None]
    if len(trio) > 1:
        why = f"{why} (E_M spread {max(trio) - min(trio):.3f} m against {noise_m:g} m of noise)"
    vals = "; ".join(f"{baseline if k == 'pid' else k} E_M {_fmt(em.get(k))} m, T_C {_fmt(tc.get(k))} s"
                     for k in by)
    unstable = [k for k in by if not by[k].get("stable", True)]
    if unstable:
        def what(k):
            r = by[k]
            at = r.get("unstable_at_s")
            return (f"{baseline if k == 'pid' else k} ({r.get('unstable_reason') or 'unstable'}"
                    + (f" from {at:.2f} s" if isinstance(at, (int, float)) else "") + ")")
        why += "; unstable: " + ", ".join(what(k) for k in unstable)
    return ClaimRow(
        f"ADMC < MRAC < PID in E_M and T_C ({plant_name}, {scenario}, PID {baseline})", "section 4.1.4",
        "E_M ADMC < MRAC < PID; T_C ADMC < MRAC < PID", vals, status,
        f"{why}: E_M ADMC {_fmt(em.get('admc'))} / MRAC {_fmt(em.get('mrac'))} / PID {_fmt(em.get('pid'))} m, "
        f"T_C {_fmt(tc.get('admc'))} / {_fmt(tc.get('mrac'))} / {_fmt(tc.get('pid'))} s")


def table_4_4(records: list[dict], timing: bool) -> ClaimRow:
    """ADMC/PID median step time over the replay records (only when ``timing``)."""
    if not timing:
        return ClaimRow("ADMC costs about 4x a PID step", "Table 4.4", "420 / 110 us = 3.8",
                        "not measured", "partly",
                        "a timing: measured by `logtool reproduce` on the machine at hand, left out of "
                        "committed reports and of the tests")
    med = {}
    for name in ("admc", "pid"):
        v = [r["step_time_us"] for r in records if r.get("controller") == name and r.get("step_time_us")]
        med[name] = float(np.median(v)) if v else None
    if not med["admc"] or not med["pid"]:
        return ClaimRow("ADMC costs about 4x a PID step", "Table 4.4", "420 / 110 us = 3.8", "n/a",
                        "not reproduced", "no step times in the replay records")
    ratio = med["admc"] / med["pid"]
    ok = 3.8 / 1.5 <= ratio <= 3.8 * 1.5
    return ClaimRow(
        "ADMC costs about 4x a PID step", "Table 4.4", "420 / 110 us = 3.8",
        f"{med['admc']:.1f} / {med['pid']:.1f} us = {ratio:.1f}", _status(ok, ratio > 1.0),
        f"median time of one controller step in the replays (Python here, C on a Raspberry Pi in the seed); "
        f"ratio {ratio:.1f} {'within' if ok else 'outside'} a factor 1.5 of 3.8")


# ----------------------------------------------------------------------------- the runs
#: section 4.1.4's plants, load scenarios and PID baselines (pid-flown needs a flown log: not for the seed plants)
PLANTS = ("seed-arx", "seed-foptd")
LOAD_SCENARIOS = ("input-step", "output-step", "parameter-change")
BASELINES = ("pid", "pid-table-2.1")
#: the seed's heavier load (section 4.5)
LOAD_KG = 0.4


def ordering_runs(rcfg=None) -> tuple[list[ClaimRow], list[dict]]:
    """Section 4.1.4 on both seed plants, each load scenario (drop-off) and PID baseline.

    The same replay as ``logtool evaluate --plant P --scenario S --load 0.4
    --controllers autopilot,B,mrac,dmc,admc,admc-smooth`` with MRAC adapting the
    baseline's own gains (``--config '{"mrac": {"kp": .., "ki": .., "kd": ..}}'``).
    """
    from ..control.registry import pid_gains
    from .run import DEFAULT_NOISE_M, plant_models, replay
    from .scenarios import ReplayConfig

    rcfg = rcfg or ReplayConfig()
    rows, records = [], []
    for plant in PLANTS:
        models = plant_models(plant)
        for scenario in LOAD_SCENARIOS:
            for baseline in BASELINES:
                g = pid_gains(baseline, models.nominal)
                params = {"mrac": {"kp": g.kp, "ki": g.ki, "kd": g.kd}}
                names = ["autopilot", baseline, "mrac", "dmc", "admc", "admc-smooth"]
                recs, _ = replay(models, names, scenario, LOAD_KG, params=params, rcfg=rcfg)
                recs = [r.with_labels(baseline=baseline) for r in recs]
                records += recs
                by = {("pid" if r["controller"] == baseline else r["controller"]): r for r in recs}
                rows.append(ordering_row(plant, scenario, baseline,
                                         {k: by[k] for k in ("autopilot", "pid", "mrac", "dmc", "admc", "admc-smooth")},
                                         rcfg.noise_m if rcfg.noise_m is not None else DEFAULT_NOISE_M))
    return rows, records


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
                        f"{base.a[0]:.4f} -> {after.a[0]:.4f}); the RLS (lambda 0.98, rho 1000, theta(0) = 0, "
                        "with the Figure 3.4 perturbation) and the eq. 4.1 scale k.  Evaluating ADMC on the seed-arx "
                        "plant in the parameter-change scenario gives the same run.")}


def run_reproduction(timing: bool = True) -> Reproduction:
    """Every row, in the order of the module docstring, and the Figure 4.2 traces."""
    rows = [table_3_1(), eq_3_110(), table_2_3(), section_3_2_10()]
    orow, records = ordering_runs()
    rows += orow
    rows.append(table_4_4(records, timing))
    if not timing:  # a timing: not in files that are committed or compared
        records = [dataclasses.replace(r, step_time_us=None) for r in records]
    return Reproduction(tuple(rows), tuple(records), figure_4_2())
