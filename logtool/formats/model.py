"""The model file ``logtool identify`` writes: schema ``logtool.model``, version 3.

:class:`ModelFile` is the file's typed view, every section a frozen
dataclass read field by field (:mod:`logtool.formats._sections`): the sample
time ``ts_s`` (stored once, at the top), the ARX sections
(:class:`ArxSection`: ``arx``, ``refined``, ``before_release``,
``after_release``, the release disturbance's ``model``), which of them is
the model to use (:attr:`ModelFile.preferred`), ``foptd``
(:class:`FoptdSection`), ``dmc_tuning``, ``source``, ``fit_percent``,
``verdict`` (one of :data:`VERDICTS`) and its reasons and rules,
``residuals``, ``feedback_test``, ``step_response``, ``rls``,
``validation_data``, ``release_disturbance``, ``offset_study``,
``whole_interval``, ``releases``, ``segments``, ``warnings``.  A wrong type,
a missing required key, a NaN where a finite number is needed are each a
:class:`~logtool.errors.SchemaError` naming the key and the value; keys a
section does not know are kept as written.  :func:`read_model_file` /
:func:`write_model_file` put it on disk (atomically, :mod:`logtool._jsonio`).

Version 1 stored ``ts_s`` in every section (up to seven copies); it is
migrated on reading (:func:`migrate_v1`): every copy must agree, else the
file is refused naming the two that differ.  Fields and units:
docs/formats.md.

The ARX sections are plain fields (orders, coefficients, offset), not
:class:`logtool.sysid.arx.ArxModel`: this layer sits below ``io`` and
``sysid`` so that every reader can use it; :meth:`ModelFile.arx_dict` gives
the dictionary ``ArxModel.from_dict`` takes.  Which sections hold a model of
which kind, and how a replay plant is made of one, is the model-kind table
(:mod:`logtool.formats.kinds`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from .._jsonio import to_jsonable, write_json
from ..errors import SchemaError
from ..numbers import TS_RANGE_S, sample_time
from ._fields import read_document, body, check_version, need, obj
from ._sections import (BOOL, INTEGER, NUMBER, NUMBER_OR_NULL, OBJECT, TEXT, Section, bounded, choice, list_of,
                        mapping, non_negative, opt, pair, positive, req, section)

SCHEMA = "logtool.model"
VERSION = 3
#: older versions :func:`model_file_from_document` migrates
MIGRATES_FROM = (1, 2)

# Bounds a model file is held to (a model outside them is refused on reading,
# and identify does not make one).  An altitude loop needs a handful of
# coefficients; these leave a wide margin and keep a replay's work bounded.
MAX_ORDER = 10  #: largest na and nb
MAX_DELAY_SAMPLES = 500  #: largest nk
MAX_HORIZON = 5000  #: largest DMC prediction horizon p (samples) in dmc_tuning
PREFERRED = ("arx", "refined")
ARX_SECTIONS = ("arx", "refined", "before_release", "after_release")

#: the identification's verdicts on a model (:mod:`logtool.sysid.verdict`), best first
ACCEPTED, CAUTION, REJECTED = "accepted", "caution", "rejected"
VERDICTS = (ACCEPTED, CAUTION, REJECTED)
#: the verdicts whose replays are labelled (a rejected model is replayed only with --force)
WARNED_VERDICTS = (CAUTION, REJECTED)

#: the sections (paths) that held a copy of the sample time in version 1
V1_TS_PATHS = (("source",), ("arx",), ("refined",), ("before_release",), ("after_release",),
               ("release_disturbance", "model"), ("dmc_tuning",), ("rls",))
_ARX_KEYS = ("na", "nb", "nk", "a", "b")
#: the version-1 sections that had to hold a ts_s
_V1_TS_REQUIRED = (*ARX_SECTIONS, "release_disturbance", "dmc_tuning")


def check_sample_time(where: str, v) -> float:
    """A sample time in seconds inside :data:`TS_RANGE_S` (:func:`logtool.numbers.sample_time`, for a file)."""
    return sample_time(v, where, error=SchemaError, sep=" = ", parse=False)


def _no_own_ts(where: str, sec: Section, why: str) -> None:
    if "ts_s" in sec.extra:
        raise SchemaError(f"{where} holds its own 'ts_s'; expected the file's one top-level ts_s{why}")


#: the most coefficients of a polynomial (the orders are at most MAX_ORDER; a longer list is refused unread)
MAX_COEFFICIENTS = 64
_COEFFS = list_of(NUMBER, max_len=MAX_COEFFICIENTS)
_NUMS = list_of(NUMBER)
_NUMS_OR_NULL = list_of(NUMBER_OR_NULL)
_TEXTS = list_of(TEXT)
_INTERVAL = pair()
_INTERVALS = list_of(_INTERVAL)


# ---------------------------------------------------------------------- the models
@dataclass(frozen=True)
class ArxSection(Section):
    """One ARX model of the file: ``A(q) y = B(q) u(t - nk) + offset`` at the file's ``ts_s``.

    Beside the coefficients, what the writer adds (stability, DC gain, poles,
    time constants; the least-squares problem for ``arx``; the refinement's
    outcome for ``refined``; where fitted and how well for the release models).
    """

    KEYS_OF: ClassVar[str] = "na, nb, nk, a and b"

    na: int = req(INTEGER, check=bounded(1, MAX_ORDER))
    nb: int = req(INTEGER, check=bounded(1, MAX_ORDER))
    nk: int = req(INTEGER, check=bounded(0, MAX_DELAY_SAMPLES))
    a: tuple = req(_COEFFS)
    b: tuple = req(_COEFFS)
    offset: float | None = opt(NUMBER_OR_NULL)
    stable: bool | None = opt(BOOL)
    dc_gain: float | None = opt(NUMBER_OR_NULL)
    poles: tuple | None = opt(list_of(pair("[re, im]: two finite numbers")))
    pole_moduli: tuple | None = opt(_NUMS)
    dominant_time_constant_s: float | None = opt(NUMBER_OR_NULL)
    t63_s: float | None = opt(NUMBER_OR_NULL)
    condition_number: float | None = opt(NUMBER_OR_NULL)
    n_equations: int | None = opt(INTEGER)
    segment_offsets: tuple | None = opt(_NUMS_OR_NULL)
    method: str | None = opt(TEXT)
    improved: bool | None = opt(BOOL)
    converged: bool | None = opt(BOOL)
    nfev: int | None = opt(INTEGER)
    message: str | None = opt(TEXT)
    segment: tuple | None = opt(_INTERVAL)
    segments: tuple | None = opt(_INTERVALS)
    estimation_segments: tuple | None = opt(_INTERVALS)
    validation_segments: tuple | None = opt(_INTERVALS)
    n_samples: int | None = opt(INTEGER)
    fit_percent: float | None = opt(NUMBER_OR_NULL)
    fit_label: str | None = opt(TEXT)
    validation_fit_percent: float | None = opt(NUMBER_OR_NULL)
    validation_fit_label: str | None = opt(TEXT)
    validates: bool | None = opt(BOOL)
    validates_reason: str | None = opt(TEXT)
    validation_rule: str | None = opt(TEXT)

    def validate(self, where: str) -> None:
        for key, n in (("a", self.na), ("b", self.nb)):
            if len(getattr(self, key)) != n:
                raise SchemaError(f"{where}.{key} has {len(getattr(self, key))} coefficients, expected n{key} = {n}")
        _no_own_ts(where, self, f" (schema version {VERSION})")

    def coefficients(self) -> list[tuple[str, float]]:
        """``[("a1", a1), ..., ("a<na>", ...), ("b1", b1), ..., ("b<nb>", ...)]``, of whatever order."""
        return ([(f"a{i + 1}", v) for i, v in enumerate(self.a)]
                + [(f"b{i + 1}", v) for i, v in enumerate(self.b)])

    @property
    def info(self) -> dict:
        """What the writer added beside the coefficients and the offset (as written)."""
        return {k: v for k, v in self.to_dict().items() if k not in (*_ARX_KEYS, "offset")}


@dataclass(frozen=True)
class FoptdSection(Section):
    """First-order-plus-dead-time fit ``K e^(-delay s) / (tau s + 1)`` of the preferred model's step response."""

    KEYS_OF: ClassVar[str] = "K, tau_s and delay_s"

    K: float = req(NUMBER)
    tau_s: float = req(NUMBER, check=positive)
    delay_s: float = req(NUMBER, check=non_negative)
    method: str | None = opt(TEXT)
    offset: float | None = opt(NUMBER_OR_NULL)
    t1_s: float | None = opt(NUMBER_OR_NULL)
    t2_s: float | None = opt(NUMBER_OR_NULL)


@dataclass(frozen=True)
class FoptdAlternative(Section):
    """One of the FOPTD methods tried (``foptd_alternatives``): its fit, or why it failed (``error``)."""

    K: float | None = opt(NUMBER_OR_NULL)
    tau_s: float | None = opt(NUMBER_OR_NULL)
    delay_s: float | None = opt(NUMBER_OR_NULL)
    method: str | None = opt(TEXT)
    offset: float | None = opt(NUMBER_OR_NULL)
    t1_s: float | None = opt(NUMBER_OR_NULL)
    t2_s: float | None = opt(NUMBER_OR_NULL)
    error: str | None = opt(TEXT)


@dataclass(frozen=True)
class DmcTuningSection(Section):
    """DMC horizons of eq. 3.103-3.106 at the file's ``ts_s``: prediction ``p``, control ``c``, dead time ``k``."""

    KEYS_OF: ClassVar[str] = "p, c and k (the file's ts_s is its sample time)"

    p: int = req(INTEGER, check=bounded(1, MAX_HORIZON))
    c: int = req(INTEGER, check=bounded(1, MAX_HORIZON))
    k: int = req(INTEGER, check=bounded(0, MAX_DELAY_SAMPLES + 1))

    def validate(self, where: str) -> None:
        _no_own_ts(where, self, "")
        if self.c > self.p:
            raise SchemaError(f"{where}.c = {self.c!r}: expected an integer 1..{self.p} (at most p)")


@dataclass(frozen=True)
class ReleaseDisturbance(Section):
    """The flight's output disturbance at its release and its step-driven ``model``."""

    t_release_s: float | None = opt(NUMBER_OR_NULL)
    window_s: tuple | None = opt(_INTERVAL)
    plant_model: str | None = opt(TEXT)
    input: str | None = opt(TEXT)
    model: ArxSection | None = opt(section(ArxSection))
    stable: bool | None = opt(BOOL)
    dc_gain: float | None = opt(NUMBER_OR_NULL)
    fit_percent: float | None = opt(NUMBER_OR_NULL)
    fit_label: str | None = opt(TEXT)
    method: str | None = opt(TEXT)
    residual_definition: str | None = opt(TEXT)
    t_s: tuple | None = opt(_NUMS)
    residual_m: tuple | None = opt(_NUMS_OR_NULL)
    response_m: tuple | None = opt(_NUMS_OR_NULL)
    peak_m: float | None = opt(NUMBER_OR_NULL)
    peak_t_s: float | None = opt(NUMBER_OR_NULL)
    final_m: float | None = opt(NUMBER_OR_NULL)
    residual_rms_before_m: float | None = opt(NUMBER_OR_NULL)


# ---------------------------------------------------------------------- where the data came from
@dataclass(frozen=True)
class SourceLog(Section):
    """One log identified: its ``path``, ``sha256``, ``role`` (validation), ``boot``."""

    KEYS_OF: ClassVar[str] = "the log's path"

    path: str = req(TEXT)
    sha256: str | None = opt(TEXT)
    role: str | None = opt(TEXT)
    boot: int | None = opt(INTEGER)


@dataclass(frozen=True)
class Source(Section):
    """The logs, signals, segments and options of the identification."""

    logs: tuple = opt(list_of(section(SourceLog)), ())
    input: str | None = opt(TEXT)
    output: str | None = opt(TEXT)
    segments: tuple | None = opt(_INTERVALS)
    estimation_segments: tuple | None = opt(_INTERVALS)
    validation_segments: tuple | None = opt(_INTERVALS)
    segment_choice: str | None = opt(TEXT)
    hold_interval: tuple | None = opt(_INTERVAL)
    n_samples: int | None = opt(INTEGER)
    notes: tuple | None = opt(_TEXTS)
    #: the identify options as given (``options.ts_s``: the ``--ts`` option, null when chosen from the log)
    options: dict | None = opt(OBJECT)


@dataclass(frozen=True)
class Candidate(Section):
    """One candidate stretch of a log (``segments``): where, which modes, and whether it was used."""

    stretch_start_s: float | None = opt(NUMBER_OR_NULL)
    stretch_end_s: float | None = opt(NUMBER_OR_NULL)
    t_start_s: float | None = opt(NUMBER_OR_NULL)
    t_end_s: float | None = opt(NUMBER_OR_NULL)
    duration_s: float | None = opt(NUMBER_OR_NULL)
    modes: str | None = opt(TEXT)
    kind: str | None = opt(TEXT)
    offers: str | None = opt(TEXT)
    status: str | None = opt(TEXT)
    reason: str | None = opt(TEXT)
    log: str | None = opt(TEXT)


@dataclass(frozen=True)
class Release(Section):
    """A load release found in the log (``releases``)."""

    t_s: float | None = opt(NUMBER_OR_NULL)
    source: str | None = opt(TEXT)
    pwm_before: float | None = opt(NUMBER_OR_NULL)
    pwm_after: float | None = opt(NUMBER_OR_NULL)
    altitude_m: float | None = opt(NUMBER_OR_NULL)


# ---------------------------------------------------------------------- how good the model is
@dataclass(frozen=True)
class FitPercent(Section):
    """``fit_percent``: percent per data set and model (``values``, null: not computed) and ``labels``."""

    values: dict = opt(mapping(NUMBER_OR_NULL), {})
    labels: dict = opt(mapping(TEXT), {})

    @classmethod
    def from_dict(cls, d, where: str = "fit_percent") -> "FitPercent":
        if not isinstance(d, dict):
            raise SchemaError(f"{where} = {d!r:.80}: expected an object of percentages and their labels")
        labels = mapping(TEXT).read(f"{where}.labels", d["labels"]) if d.get("labels") is not None else {}
        values = {k: NUMBER_OR_NULL.read(f"{where}.{k}", v) for k, v in d.items() if k != "labels"}
        return cls(values, labels, nulls=frozenset(["labels"] if "labels" in d and d["labels"] is None else []))

    def to_dict(self) -> dict:
        out = dict(self.values)
        if self.labels or "labels" in self.nulls:
            out["labels"] = dict(self.labels) if self.labels else None
        return out

    def get(self, key: str) -> float | None:
        return self.values.get(key)

    def validation_of(self, model: str) -> float | None:
        """Model ``model``'s free-run validation fit (%): ``refined_validation`` for ``refined``, else
        ``validation`` (the ARX's).  The one place of this rule."""
        return self.values.get("refined_validation" if model == "refined" else "validation")


@dataclass(frozen=True)
class VerdictRules(Section):
    """The thresholds the verdict applied (:mod:`logtool.sysid.verdict`)."""

    fit_margin_pct: float | None = opt(NUMBER_OR_NULL)
    negative_pole: float | None = opt(NUMBER_OR_NULL)
    dc_gain_ok: tuple | None = opt(pair())
    dc_gain_possible: tuple | None = opt(pair())
    tau_max_s: float | None = opt(NUMBER_OR_NULL)


@dataclass(frozen=True)
class StaticBaseline(Section):
    """The static model ``y = gain u + offset`` the dynamic one must beat."""

    gain: float | None = opt(NUMBER_OR_NULL)
    offset: float | None = opt(NUMBER_OR_NULL)


@dataclass(frozen=True)
class Correlation(Section):
    """A residual test (MATLAB ``resid``): correlations at ``lags`` (samples), the 99 % ``bound``, the outcome."""

    KEYS_OF: ClassVar[str] = "lags and values"

    lags: tuple = req(list_of(INTEGER))
    values: tuple = req(_NUMS_OR_NULL)
    bound: float | None = opt(NUMBER_OR_NULL)
    outside: int | None = opt(INTEGER)
    outside_positive_lags: int | None = opt(INTEGER)
    outside_negative_lags: int | None = opt(INTEGER)
    passed: bool | None = opt(BOOL, key="pass")
    verdict: str | None = opt(TEXT)
    feedback_note: str | None = opt(TEXT)
    #: the Ljung-Box portmanteau p-value of whiteness (autocorrelation only; version 3)
    ljung_box_p: float | None = opt(NUMBER_OR_NULL)

    def validate(self, where: str) -> None:
        if len(self.lags) != len(self.values):
            raise SchemaError(f"{where}.values has {len(self.values)} values, expected one per lag "
                              f"({len(self.lags)})")


@dataclass(frozen=True)
class Residuals(Section):
    """The residual tests of the preferred model: whiteness (``autocorrelation``) and ``cross_correlation``."""

    n: int | None = opt(INTEGER)
    method: str | None = opt(TEXT)
    autocorrelation: Correlation | None = opt(section(Correlation))
    cross_correlation: Correlation | None = opt(section(Correlation))


@dataclass(frozen=True)
class FeedbackTest(Section):
    """The F test for feedback in the data (future inputs explaining the residuals)."""

    f_statistic: float | None = opt(NUMBER_OR_NULL)
    p_value: float | None = opt(NUMBER_OR_NULL)
    n_future: int | None = opt(INTEGER)
    feedback: bool | None = opt(BOOL)
    verdict: str | None = opt(TEXT)


# ---------------------------------------------------------------------- traces
@dataclass(frozen=True)
class StepResponse(Section):
    """The preferred model's unit-step response: ``y`` (m) at ``t_s`` (s)."""

    KEYS_OF: ClassVar[str] = "t_s and y"

    t_s: tuple = req(_NUMS)
    y: tuple = req(_NUMS_OR_NULL)
    model: str | None = opt(TEXT)

    def validate(self, where: str) -> None:
        _same_length(where, self, ("t_s", "y"))


@dataclass(frozen=True)
class ValidationData(Section):
    """The validation data and the named ``model``'s free-run simulation of it."""

    KEYS_OF: ClassVar[str] = "t_s, y_measured and y_simulated"

    t_s: tuple = req(_NUMS)
    y_measured: tuple = req(_NUMS_OR_NULL)
    y_simulated: tuple = req(_NUMS_OR_NULL)
    u: tuple | None = opt(_NUMS_OR_NULL)
    model: str | None = opt(TEXT)

    def validate(self, where: str) -> None:
        _same_length(where, self, ("t_s", "y_measured", "y_simulated", *(("u",) if self.u is not None else ())))


def _same_length(where: str, sec: Section, keys: tuple) -> None:
    n = len(getattr(sec, keys[0]))
    for k in keys[1:]:
        if len(getattr(sec, k)) != n:
            raise SchemaError(f"{where}.{k} has {len(getattr(sec, k))} values, expected one per "
                              f"{keys[0]} ({n})")


@dataclass(frozen=True)
class RlsRelease(Section):
    """How RLS saw one release: a1 either side, its change and the settling time."""

    t_s: float | None = opt(NUMBER_OR_NULL)
    a1_before: float | None = opt(NUMBER_OR_NULL)
    a1_after: float | None = opt(NUMBER_OR_NULL)
    delta_a1: float | None = opt(NUMBER_OR_NULL)
    settling_time_s: float | None = opt(NUMBER_OR_NULL)
    settle_band: float | None = opt(NUMBER_OR_NULL)
    memory_s: float | None = opt(NUMBER_OR_NULL)
    after_window_s: tuple | None = opt(_INTERVAL)


def _is_trajectory(key: str) -> bool:
    return len(key) > 1 and key[0] in "ab" and key[1:].isdigit()


@dataclass(frozen=True)
class RlsTrace(Section):
    """RLS over the holding interval: ``trajectories`` (``a1``..``a<na>``, ``b1``..``b<nb>``) at ``t_s``."""

    KEYS_OF: ClassVar[str] = "t_s"

    t_s: tuple = req(_NUMS)
    lam: float | None = opt(NUMBER_OR_NULL)
    rho: float | None = opt(NUMBER_OR_NULL)
    segment: tuple | None = opt(_INTERVAL)
    common_offset: float | None = opt(NUMBER_OR_NULL)
    releases: tuple = opt(list_of(section(RlsRelease)), ())
    final: dict | None = opt(mapping(NUMBER_OR_NULL))
    #: one estimate per sample for each coefficient, keyed ``a1``.. ``b<nb>`` (each a key of ``rls`` in the file)
    trajectories: dict = opt(mapping(_NUMS_OR_NULL), {})

    @classmethod
    def from_dict(cls, d, where: str = "rls") -> "RlsTrace":
        if not isinstance(d, dict):
            raise SchemaError(f"{where} = {d!r:.80}: expected an object (RlsTrace)")
        rls = super().from_dict({k: v for k, v in d.items() if not _is_trajectory(k)}, where)
        traj = {k: _NUMS_OR_NULL.read(f"{where}.{k}", v) for k, v in d.items() if _is_trajectory(k)}
        rls = dataclasses.replace(rls, trajectories=traj)
        rls.validate(where)
        return rls

    def validate(self, where: str) -> None:
        for k, v in self.trajectories.items():
            if len(v) != len(self.t_s):
                raise SchemaError(f"{where}.{k} has {len(v)} values, expected one per t_s ({len(self.t_s)})")

    def to_dict(self) -> dict:
        d = super().to_dict()
        traj = d.pop("trajectories", {})
        head = {k: d.pop(k) for k in ("lam", "rho", "t_s", "segment", "common_offset") if k in d}
        return {**head, **traj, **d}


@dataclass(frozen=True)
class OffsetMode(Section):
    """One offset mode of the offset study: the ARX fitted with it, or why it failed."""

    validation: float | None = opt(NUMBER_OR_NULL)
    dc_gain: float | None = opt(NUMBER_OR_NULL)
    static_offset_m: float | None = opt(NUMBER_OR_NULL)
    error: str | None = opt(TEXT)


@dataclass(frozen=True)
class WholeInterval(Section):
    """The untrimmed holding interval scored like the trimmed data (or why it could not be)."""

    segments: tuple | None = opt(_INTERVALS)
    validation: float | None = opt(NUMBER_OR_NULL)
    validation_static_baseline: float | None = opt(NUMBER_OR_NULL)
    validation_identity_baseline: float | None = opt(NUMBER_OR_NULL)
    dc_gain: float | None = opt(NUMBER_OR_NULL)
    stable: bool | None = opt(BOOL)
    error: str | None = opt(TEXT)


#: the vertical loops ``logtool identify`` tries (:mod:`logtool.sysid.loops`)
LOOP_NAMES = ("position", "velocity", "thrust")
#: a loop's verdicts: a model's (:data:`VERDICTS`), the output following its command, or no model and why
TRACKS, REFUSED = "tracks", "refused"
LOOP_VERDICTS = (*VERDICTS, TRACKS, REFUSED)
_NUMBERS_OR_NULL = list_of(NUMBER_OR_NULL)
_PAIR = pair()


@dataclass(frozen=True)
class LoopSection(Section):
    """One loop of ``loops`` (:mod:`logtool.sysid.loops`): what was tried, the verdict and the numbers.

    Every key is written (null when not computed: a refused loop has only its
    reasons).  The model ``A(q) (y - y_offset) = B(q) (u(t - nk) - u_offset)`` is
    simulated free-run on ``validation_u`` from the first ``validation_skip``
    measured samples of ``validation_y`` to give ``fit_validation_pct``; the static
    ``y = static_gain u + static_offset`` and pure-delay ``y = delay_baseline_gain
    u(t - delay_baseline_nk) + delay_baseline_offset`` baselines are scored on the
    same samples; the ``*_estimation_pct`` fits the same way on ``estimation_u``,
    ``estimation_y`` cut into segments of ``estimation_lengths``, each from its own
    ``estimation_skip``: every fit rebuilds from the file alone.
    """

    WRITE_NULLS: ClassVar[bool] = True
    KEYS_OF: ClassVar[str] = "loop, input, output, ts_s, verdict, verdict_reasons"

    loop: str = req(choice(LOOP_NAMES))
    input: str = req(TEXT)
    output: str = req(TEXT)
    ts_s: float | None = req(NUMBER, null=True, check=positive)
    verdict: str = req(choice(LOOP_VERDICTS))
    verdict_reasons: tuple = req(_TEXTS)
    dc_gain: float | None = opt(NUMBER_OR_NULL)
    dc_gain_ci95: tuple | None = opt(_PAIR)
    t63_s: float | None = opt(NUMBER_OR_NULL)
    t63_ci95_s: tuple | None = opt(_PAIR)
    delay_s: float | None = opt(NUMBER_OR_NULL)
    delay_ci95_s: tuple | None = opt(_PAIR)
    fit_validation_pct: float | None = opt(NUMBER_OR_NULL)
    fit_static_baseline_pct: float | None = opt(NUMBER_OR_NULL)
    fit_delay_baseline_pct: float | None = opt(NUMBER_OR_NULL)
    margin_static: float | None = opt(NUMBER_OR_NULL)
    margin_delay: float | None = opt(NUMBER_OR_NULL)
    coherent_band_hz: tuple | None = opt(_PAIR)
    band_gain_error_db: float | None = opt(NUMBER_OR_NULL)
    band_phase_error_deg: float | None = opt(NUMBER_OR_NULL)
    na: int | None = opt(INTEGER, check=bounded(1, MAX_ORDER))
    nb: int | None = opt(INTEGER, check=bounded(1, MAX_ORDER))
    nk: int | None = opt(INTEGER, check=bounded(0, MAX_DELAY_SAMPLES))
    a: tuple | None = opt(_NUMBERS_OR_NULL)
    b: tuple | None = opt(_NUMBERS_OR_NULL)
    coefficient_ci95: tuple | None = opt(list_of(_PAIR))
    poles: tuple | None = opt(list_of(_PAIR))
    stable: bool | None = opt(BOOL)
    u_offset: float | None = opt(NUMBER_OR_NULL)
    y_offset: float | None = opt(NUMBER_OR_NULL)
    hover_thrust: float | None = opt(NUMBER_OR_NULL)
    static_gain: float | None = opt(NUMBER_OR_NULL)
    static_offset: float | None = opt(NUMBER_OR_NULL)
    delay_baseline_nk: int | None = opt(INTEGER, check=bounded(0, MAX_DELAY_SAMPLES))
    delay_baseline_gain: float | None = opt(NUMBER_OR_NULL)
    delay_baseline_offset: float | None = opt(NUMBER_OR_NULL)
    tracking_error_rms: float | None = opt(NUMBER_OR_NULL)
    lag_bound_s: float | None = opt(NUMBER_OR_NULL)
    whiteness_max_abs: float | None = opt(NUMBER_OR_NULL)
    whiteness_bound: float | None = opt(NUMBER_OR_NULL)
    whiteness_pass: bool | None = opt(BOOL)
    ljung_box_p: float | None = opt(NUMBER_OR_NULL)
    cross_correlation_max_abs: float | None = opt(NUMBER_OR_NULL)
    cross_correlation_pass: bool | None = opt(BOOL)
    command_std: float | None = opt(NUMBER_OR_NULL)
    airborne_s: float | None = opt(NUMBER_OR_NULL)
    #: a refused loop's stretch where its command does move (sysid.loops.excited_window), and that std
    excited_window_s: tuple | None = opt(_PAIR)
    excited_command_std: float | None = opt(NUMBER_OR_NULL)
    validation_on: str | None = opt(TEXT)
    validation_skip: int | None = opt(INTEGER, check=bounded(0, MAX_DELAY_SAMPLES))
    validation_u: tuple | None = opt(list_of(NUMBER))
    validation_y: tuple | None = opt(list_of(NUMBER))
    #: null, or ``{"args": [identify's options] | null (a new flight), "why": text}`` (sysid.pipeline.remedy)
    remedy: dict | None = opt(OBJECT)
    # the output-error refinement (logtool.sysid.oe): ``a``, ``b``, ``nk`` above are the refined
    # (free-run simulation) model; the scan's one-step (equation-error) estimate it started from, the
    # start that won, the noise model ``D`` whose innovations the residual tests judge, and the
    # estimation data with its fits (model, static and pure delay, from ``estimation_skip``)
    criterion: str | None = opt(TEXT)
    refined_from: str | None = opt(TEXT)
    refinement_nfev: int | None = opt(INTEGER, check=bounded(0, 10_000))
    one_step_nk: int | None = opt(INTEGER, check=bounded(0, MAX_DELAY_SAMPLES))
    one_step_a: tuple | None = opt(_NUMBERS_OR_NULL)
    one_step_b: tuple | None = opt(_NUMBERS_OR_NULL)
    noise_d: tuple | None = opt(_NUMBERS_OR_NULL)
    fit_estimation_pct: float | None = opt(NUMBER_OR_NULL)
    fit_static_estimation_pct: float | None = opt(NUMBER_OR_NULL)
    fit_delay_estimation_pct: float | None = opt(NUMBER_OR_NULL)
    estimation_skip: int | None = opt(INTEGER, check=bounded(0, MAX_DELAY_SAMPLES))
    estimation_u: tuple | None = opt(list_of(NUMBER))
    estimation_y: tuple | None = opt(list_of(NUMBER))
    # the estimation data is the concatenation of segments of these lengths (the runs between load
    # releases' transients), each simulated from its own first samples and scored from its own
    # ``estimation_skip``
    estimation_lengths: tuple | None = opt(list_of(INTEGER))


# ---------------------------------------------------------------------- the file
#: sections of model kinds that the file does not declare (a new kind's rows, :mod:`logtool.formats.kinds`):
#: their key -> their Section class; read and written like the declared ones
EXTRA_SECTIONS: dict[str, type] = {}


def _preferred_key(where: str, v) -> None:
    if v not in PREFERRED:
        raise SchemaError(f"{where} = {v!r}: expected one of {', '.join(PREFERRED)}")


@dataclass(frozen=True)
class ModelFile(Section):
    """A model file's content (version 3); see the module docstring and docs/formats.md.

    Every section is typed; keys the file does not know are kept in ``extra``
    (a newer logtool may add some), and sections of a model kind registered
    in :mod:`logtool.formats.kinds` in ``kind_sections``.
    """

    TOP: ClassVar[bool] = True
    KEYS_OF: ClassVar[str] = "the output of logtool identify"

    ts_s: float = req(NUMBER, check=check_sample_time)
    preferred: str = req(TEXT, check=_preferred_key)
    arx: ArxSection = req(section(ArxSection))
    refined: ArxSection | None = opt(section(ArxSection))
    before_release: ArxSection | None = opt(section(ArxSection))
    after_release: ArxSection | None = opt(section(ArxSection))
    release_disturbance: ReleaseDisturbance | None = opt(section(ReleaseDisturbance))
    foptd: FoptdSection | None = opt(section(FoptdSection))
    dmc_tuning: DmcTuningSection | None = opt(section(DmcTuningSection))
    logtool_version: str | None = opt(TEXT)
    source: Source | None = opt(section(Source))
    segments: tuple | None = opt(list_of(section(Candidate)))
    preferred_reason: str | None = opt(TEXT)
    stable: bool | None = opt(BOOL)
    fit_percent: FitPercent | None = opt(section(FitPercent))
    verdict: str | None = opt(choice(VERDICTS))
    verdict_reasons: tuple | None = opt(_TEXTS)
    verdict_rules: VerdictRules | None = opt(section(VerdictRules))
    plant: str | None = opt(TEXT)
    baseline_verdict: str | None = opt(TEXT)
    beats_static_baseline: bool | None = opt(BOOL)
    steady_state_error_m: float | None = opt(NUMBER_OR_NULL)
    static_baseline: StaticBaseline | None = opt(section(StaticBaseline))
    residuals: Residuals | None = opt(section(Residuals))
    feedback_test: FeedbackTest | None = opt(section(FeedbackTest))
    foptd_alternatives: tuple | None = opt(list_of(section(FoptdAlternative)))
    step_response: StepResponse | None = opt(section(StepResponse))
    rls: RlsTrace | None = opt(section(RlsTrace))
    validation_data: ValidationData | None = opt(section(ValidationData))
    offset_study: dict | None = opt(mapping(section(OffsetMode)))
    whole_interval: WholeInterval | None = opt(section(WholeInterval))
    releases: tuple | None = opt(list_of(section(Release)))
    warnings: tuple | None = opt(_TEXTS)
    loops: tuple | None = opt(list_of(section(LoopSection)))
    preferred_loop: str | None = opt(choice(LOOP_NAMES))
    #: sections of registered model kinds the file does not declare (:data:`EXTRA_SECTIONS`), by key
    kind_sections: dict = field(default_factory=dict, kw_only=True)

    # ------------------------------------------------------------------ the rules
    @property
    def preferred_section(self) -> ArxSection:
        """The model to use (replay, report, summaries): the section named by ``preferred``.

        The writer (``logtool identify``) names ``refined`` only when the
        output-error refinement beats the least-squares ARX on validation
        (else ``arx``), and always writes ``preferred``, so a file names the
        section it means.  A version-1 file without ``preferred`` is migrated
        to ``arx``: the writer's model unless a refinement was chosen, never a
        ``refined`` section that was not.
        """
        return self.refined if self.preferred == "refined" else self.arx

    @property
    def preferred_validation_fit(self) -> float | None:
        """The preferred model's free-run validation fit (%) (:meth:`FitPercent.validation_of`), None
        when the file has no fits."""
        return None if self.fit_percent is None else self.fit_percent.validation_of(self.preferred)

    @property
    def source_log(self) -> str | None:
        """The path of the first log identified (None when the file does not say)."""
        logs = self.source.logs if self.source is not None else ()
        return logs[0].path if logs else None

    def validate(self, where: str) -> None:
        if self.preferred == "refined" and self.refined is None:
            raise SchemaError("preferred = 'refined' but the file has no 'refined' model")

    # ------------------------------------------------------------------ sections by name
    def section(self, name: str):
        """The model section ``name``: an ARX one (``arx``, ``refined``, ``before_release``,
        ``after_release``, ``release_disturbance`` for its model), ``foptd``, or a registered
        kind's; None when the file has none."""
        if name == "release_disturbance":
            return None if self.release_disturbance is None else self.release_disturbance.model
        if name in self.kind_sections:
            return self.kind_sections[name]
        if name not in (*ARX_SECTIONS, "foptd") and name not in EXTRA_SECTIONS:
            raise KeyError(name)
        return getattr(self, name, None)

    def arx_dict(self, name: str | None = None) -> dict | None:
        """Section ``name`` (default: the preferred one) as ``ArxModel.from_dict`` takes it, with ``ts_s``."""
        s = self.preferred_section if name is None else self.section(name)
        if s is None:
            return None
        return {"na": s.na, "nb": s.nb, "nk": s.nk, "a": list(s.a), "b": list(s.b), "ts_s": self.ts_s,
                "offset": s.offset or 0.0}

    def dmc_dict(self) -> dict | None:
        """``dmc_tuning`` with the file's ``ts_s`` (as ``DmcTuning.from_dict`` takes it), None when absent."""
        t = self.dmc_tuning
        return None if t is None else {**t.to_dict(), "ts_s": self.ts_s}

    @property
    def sections(self) -> dict:
        """The top-level keys the file does not declare, as written."""
        return dict(self.extra)

    def get(self, key: str, default=None):
        """A top-level key of the document as written (typed sections as their dictionaries)."""
        return self.to_dict().get(key, default)

    # ------------------------------------------------------------------ dicts
    def to_dict(self) -> dict:
        """The document (version 3, without the schema header), JSON-ready."""
        d = super().to_dict()  # the declared keys and those it does not know, in the order read
        d.update({k: v.to_dict() for k, v in self.kind_sections.items()})
        if self.order:
            d = {**{k: d[k] for k in self.order if k in d}, **d}
        return to_jsonable(d)

    @classmethod
    def carried(cls, key: str) -> bool:
        return key not in EXTRA_SECTIONS  # a registered kind's section is typed after reading

    @classmethod
    def from_dict(cls, d: dict, where: str = "model file") -> "ModelFile":
        """A version-2 document (header optional); every refusal is a :class:`SchemaError` naming the key.

        Required: ``ts_s``, ``arx``, ``preferred``; every other section is checked when present.
        """
        obj("model file", d, "a JSON object")
        d = body(d)
        if "arx" not in d:
            raise SchemaError("model file has no 'arx' section; expected the output of logtool identify")
        mf = super().from_dict(d, where)
        typed = {k: EXTRA_SECTIONS[k].from_dict(v, k) for k, v in mf.extra.items()
                 if k in EXTRA_SECTIONS and v is not None}
        if not typed:
            return mf
        return dataclasses.replace(mf, extra={k: v for k, v in mf.extra.items() if k not in typed},
                                   kind_sections=typed)


def _at(d: dict, path: tuple):
    for key in path:
        if not isinstance(d, dict):
            return None
        d = d.get(key)
    return d


def migrate_v1(d: dict) -> dict:
    """A version-1 document (``ts_s`` in every section) as version 2 (``ts_s`` once, at the top).

    Every copy (:data:`V1_TS_PATHS`) must agree (to 1e-9 relative); two that
    differ are a :class:`SchemaError` naming both.  A file without
    ``preferred`` gets ``arx`` (see :attr:`ModelFile.preferred_section`).
    ``logtool identify`` writes version 3 directly (this is for files on disk only; :func:`migrate_v2` follows).
    """
    d = {k: (dict(v) if isinstance(v, dict) else v) for k, v in body(d).items()}
    if "arx" not in d:
        raise SchemaError("model file has no 'arx' section; expected the output of logtool identify")
    if isinstance(d.get("release_disturbance"), dict) and isinstance(d["release_disturbance"].get("model"), dict):
        d["release_disturbance"]["model"] = dict(d["release_disturbance"]["model"])
    found = []
    for path in V1_TS_PATHS:
        sec = _at(d, path)
        name = ".".join(path)
        if isinstance(sec, dict) and path[0] in _V1_TS_REQUIRED:
            # version 1 required a sample time in each model section
            keys = ("p", "c", "k") if path == ("dmc_tuning",) else _ARX_KEYS
            for key in (*keys, "ts_s"):
                need(sec, key, name, f"{', '.join(keys)} and ts_s (schema version 1)")
        if isinstance(sec, dict) and "ts_s" in sec:
            found.append((f"{name}.ts_s", check_sample_time(f"{name}.ts_s", sec["ts_s"])))
            if path != ("source",):
                del sec["ts_s"]
    if not found:
        raise SchemaError("model file (schema version 1) has no ts_s in any section; expected the sample "
                          "time in source.ts_s and arx.ts_s")
    first_where, ts = found[0]
    for where, v in found[1:]:
        if not math.isclose(v, ts, rel_tol=1e-9):
            raise SchemaError(f"model file (schema version 1): {where} = {v!r} but {first_where} = {ts!r}; "
                              "expected one sample time for the whole file")
    if isinstance(d.get("source"), dict):
        d["source"].pop("ts_s", None)
    d.setdefault("preferred", "arx")
    if d["preferred"] is None:
        d["preferred"] = "arx"
    return {"ts_s": ts, **d}


def model_file_from_document(doc: dict) -> ModelFile:
    """A ``logtool.model`` document of version 3, or of version 1 or 2 migrated (:func:`migrate_v1`, :func:`migrate_v2`)."""
    version = check_version(doc, SCHEMA, VERSION, MIGRATES_FROM)
    return ModelFile.from_dict(migrate_v2(migrate_v1(doc) if version == 1 else doc))


def migrate_v2(d: dict) -> dict:
    """A version-2 document as version 3: version 3 added the optional ``loops`` and
    ``preferred_loop`` (:class:`LoopSection`); a version-2 file has neither, and
    a ``loops`` key it holds (none was ever written) is read as it
    would be read in a version-3 file.  Nothing else changed."""
    return body(d)


def read_model_file(path: str | Path) -> ModelFile:
    """Read a model file (version 3, or 1 or 2 migrated); every refusal names the file and the field."""
    return read_document(path, SCHEMA, (*MIGRATES_FROM, VERSION), model_file_from_document)


def write_model_file(model: ModelFile, path: str | Path, doc: dict | None = None) -> Path:
    """Write ``model`` as a version-3 file, atomically; ``doc``: its ``to_dict()`` when the caller has it."""
    return write_json(path, model.to_dict() if doc is None else doc, SCHEMA, VERSION)


__all__ = ["SCHEMA", "VERSION", "MIGRATES_FROM", "MAX_ORDER", "MAX_DELAY_SAMPLES", "TS_RANGE_S", "MAX_HORIZON",
           "PREFERRED", "ARX_SECTIONS", "VERDICTS", "ACCEPTED", "CAUTION", "REJECTED", "WARNED_VERDICTS",
           "EXTRA_SECTIONS", "ArxSection", "FoptdSection", "FoptdAlternative", "DmcTuningSection",
           "ReleaseDisturbance", "SourceLog", "Source", "Candidate", "Release", "FitPercent", "VerdictRules",
           "StaticBaseline", "Correlation", "Residuals", "FeedbackTest", "StepResponse", "ValidationData",
           "RlsRelease", "RlsTrace", "OffsetMode", "WholeInterval", "ModelFile", "check_sample_time", "migrate_v1",
           "model_file_from_document", "migrate_v2", "LoopSection", "LOOP_NAMES",
           "LOOP_VERDICTS", "TRACKS", "REFUSED", "read_model_file", "write_model_file"]
