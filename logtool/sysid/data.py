"""Identification data from flight logs: channels, resampling, segment choice, merging.

The identified model maps the altitude command (``CTUN.DAlt``, m) to the
altitude (m): the closed loop of the vehicle's own inner controller (see
``docs/replay.md``; the seed's models take position commands as input, its
section 2.2).

Choices a control engineer would make, written down:

* **Sample time.** Default: the median sample interval of the output channel
  (CTUN is logged at ~10 Hz); a sample time ``ts_s`` finer than :data:`FINEST_TS_FRACTION`
  of it is refused (interpolated samples carry no information).  Both channels are resampled onto one uniform
  grid by linear interpolation (:func:`logtool.channels.resample`), after a
  moving average over the new sample time when ``ts_s`` is coarser than the
  log (anti-aliasing, :func:`_antialias`).
* **Automatic segment.** Airborne (:func:`logtool.events.airborne_intervals`)
  and in an altitude-holding mode (:data:`HOLDING_MODES`); the longest such
  interval, shrunk by :data:`TAKEOFF_MARGIN_S` after take-off,
  :data:`LANDING_MARGIN_S` before landing and :data:`MODE_MARGIN_S` after the
  mode change.  The landing descent (:func:`landing_start_s`: the final
  sustained fall of the altitude command that ends at touch-down) is found
  and recorded (``IdData.landing_t_s``) but kept in the main model's data: it
  is often the largest command move of a flight and excites the loop (on the
  real ALT_HOLD log it lifts the validation fit from 73 % to 93 %).  The
  before/after-release models, which describe the hover on each side of the
  release, end :data:`LANDING_GUARD_S` before it.  Then (``trim=True``, the default) stretches where the command
  stays within :data:`QUIET_BAND_M` for longer than :data:`QUIET_MIN_S` are cut
  out, keeping :data:`SETTLE_S` after the last move and :data:`LEAD_S` before
  the next one: a constant command carries no information about the
  command-to-altitude dynamics (the excitation condition of seed section
  3.1.5) and such stretches only teach the model the slow disturbance
  (barometer drift, wind).  The pieces are merged as separate experiments.
* **Load releases.** The automatic segment leaves out 1 s before to 10 s
  after each release (:data:`RELEASE_BEFORE_S`, :data:`RELEASE_AFTER_S`): the
  altitude jump is an unmeasured disturbance, not a response to the command.
* **Gaps and NaNs.** Non-finite samples are dropped; a gap in either channel
  longer than :data:`GAP_FACTOR` sample times splits the data (regressors
  are never built across it).  More than :data:`MAX_BAD_FRACTION` of bad
  samples is refused.
* **Offsets.** See :data:`OFFSET_MODES`.  The default, ``"segment"``,
  estimates one constant term per segment (experiment) in the ARX equation on
  raw values, and every free run (validation included) gets its segment's
  constant by least squares, as MATLAB's ``compare`` estimates each
  experiment's initial conditions (the static baseline gets the same one
  constant per segment): the barometric altitude's zero drifts during a
  flight (on the real ALT_HOLD log, Alt - DAlt wanders by ~1 m at a constant
  command), and that is a condition of each segment, not dynamics.  The static relation command -> altitude (the DC gain) is kept.
  ``"constant"``: one estimated constant term for all data (keeps it too, but
  a drifting zero between segments then biases the gain).  ``"common"``
  subtracts one common value (the first measured output) from both signals:
  keeps it.  ``"means"`` subtracts separate means from input and output: it
  shifts the static relation by ``mean(y) - g mean(u)`` and is offered only to
  show that.  ``"none"`` fits raw values without a constant.  ``logtool
  identify`` reports the validation fit under every mode (``offset_study``).
* **Estimation / validation.** The first two thirds of the samples (across
  merged segments, in time order) estimate, the last third validates; or a
  second log (``validate=``) validates the model of the first.
"""

from __future__ import annotations

import math
import warnings
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import channels as _channels
from .. import events as _events
from ..errors import ChannelError, ConfigError, IdentificationError, LogtoolError, NumericalWarning
from ..numbers import sample_time
from ..signal import median_interval_s

#: Flight modes in which ArduCopter holds altitude on the command (CTUN.DAlt).
HOLDING_MODES = (
    "ALT_HOLD", "LOITER", "POSHOLD", "AUTO", "GUIDED", "RTL", "SMART_RTL", "BRAKE", "SPORT",
    "FLOWHOLD", "ZIGZAG", "CIRCLE", "GUIDED_NOGPS", "AUTO_RTL",
)
#: Flight modes in which the pilot's throttle drives the motors' collective thrust.
MANUAL_MODES = ("STABILIZE", "ACRO", "DRIFT")
#: Channels that are a throttle (the input of a manual-throttle stretch).
THROTTLE_SOURCES = ("CTUN.ThO", "CTUN.ThrOut", "CTUN.ThI", "CTUN.ThrIn")
#: Stretches shorter than this (s, after the margins) are too short to estimate and validate on.
MIN_CANDIDATE_S = 10.0
#: Stretches of the same kind of mode closer than this (s) are one.
MERGE_GAP_S = 1.0
#: The input copies the output when they never differ by more than this fraction of its size.
COPY_TOL = 1e-6
#: A throttle (0..1) moving less than this in a stretch does not excite it.
QUIET_BAND_THROTTLE = 0.01
TAKEOFF_MARGIN_S = 5.0
LANDING_MARGIN_S = 5.0
#: Data kept off before the start of the landing descent (s).
LANDING_GUARD_S = 1.0
#: A landing descent: the command falls faster than this (m/s, over 1 s) ...
LANDING_RATE_M_S = 0.15
#: ... by at least this much in all (m), ending within LANDING_END_S of the airborne end.
LANDING_DROP_M = 0.5
LANDING_END_S = 6.0
MODE_MARGIN_S = 1.0
QUIET_BAND_M = 0.05
QUIET_MIN_S = 20.0
SETTLE_S = 10.0
LEAD_S = 2.0
MIN_PIECE_S = 5.0
GAP_FACTOR = 5.0
RELEASE_BEFORE_S = 1.0
RELEASE_AFTER_S = 10.0
MAX_BAD_FRACTION = 0.2
#: a sample time below this fraction of the log's own median sample interval is refused
FINEST_TS_FRACTION = 0.9
OFFSET_MODES = ("segment", "constant", "common", "means", "none")
DEFAULT_INPUT = "CTUN.DAlt"


@dataclass(frozen=True)
class Piece:
    """One contiguous stretch of uniformly sampled data."""

    t_s: np.ndarray
    u: np.ndarray
    y: np.ndarray

    @property
    def span(self) -> tuple[float, float]:
        return (float(self.t_s[0]), float(self.t_s[-1]))

    def __len__(self) -> int:
        return int(self.t_s.size)


@dataclass(frozen=True)
class IdData:
    """Identification data: pieces of (u, y) at ``ts_s``, with how they were chosen."""

    pieces: tuple
    ts_s: float
    input: str
    output: str
    logs: tuple  # ({"path", "sha256"}, ...)
    segment_choice: str
    notes: tuple = ()
    hold_interval: tuple | None = None
    #: start of the landing descent in the first log's automatic segment (s), if found
    landing_t_s: float | None = None
    #: every log's candidate stretches (:class:`Candidate` dicts with the log's name)
    candidates: tuple = ()

    @property
    def n(self) -> int:
        return sum(len(p) for p in self.pieces)

    @property
    def segments(self) -> list[list[float]]:
        return [list(p.span) for p in self.pieces]

    def pairs(self) -> list[tuple[np.ndarray, np.ndarray]]:
        return [(p.u, p.y) for p in self.pieces]

    def with_pieces(self, pieces, **kw) -> "IdData":
        d = dict(
            pieces=tuple(pieces), ts_s=self.ts_s, input=self.input, output=self.output,
            logs=self.logs, segment_choice=self.segment_choice, notes=self.notes,
            hold_interval=self.hold_interval, landing_t_s=self.landing_t_s, candidates=self.candidates,
        )
        d.update(kw)
        return IdData(**d)


def _channel(log, spec: str | None, default_name: str):
    if spec is None:
        return _channels.get(log, default_name)
    if "." in spec:
        return _channels.field(log, spec)
    return _channels.get(log, spec)


class LogSource:
    """One log as :func:`build` reads it: its hash, input and output channels, and,
    when first asked, its holding interval and load releases.

    ``logtool identify`` builds one log several ways (trimmed, untrimmed, with the
    releases for RLS); it passes the same sources to each :func:`build`, so that the
    log is hashed, its channels extracted and its events searched once.
    :attr:`computed` counts each result made (``candidates``, ``holding``,
    ``releases``, ``piece``), so that a caller can see what asking again saved.
    """

    def __init__(self, log, input: str | None = DEFAULT_INPUT, output: str | None = None,
                 load_channel: str | None = None, sha256: str | None = None) -> None:
        self.log = log
        self.key = (input, output, load_channel)
        self.path = Path(str(log.path))
        # the file's hash is its reader's (workflows.identify): sysid does no file I/O
        self.info = {"path": str(self.path), "sha256": sha256}
        if getattr(log, "boot", None) is not None:
            self.info["boot"] = log.boot
        if getattr(log, "flight", None) is not None:
            self.info["flight"] = log.flight
        self.u = _channel(log, input, "desired_altitude")
        #: why the output is not the altitude channel's own source (None when it is)
        self.altitude_note = None
        if output is None:
            source, self.altitude_note = _channels.identification_altitude(log)
            self.y = _channels.get(log, "altitude", source=source)
        else:
            self.y = _channel(log, output, "altitude")
        if self.u.unit != self.y.unit and "1" not in (self.u.unit, self.y.unit):
            warnings.warn(
                f"input {self.u.source} is in {self.u.unit} and output {self.y.source} in {self.y.unit}: "
                "the DC gain is then not dimensionless",
                NumericalWarning,
                stacklevel=3,
            )
        self._holding = None
        self._candidates = None
        self._releases = None
        self._pieces: dict = {}
        self.computed: Counter = Counter()

    def candidates(self, ts_s: float) -> tuple:
        """:func:`candidate_segments` of the log at ``ts_s``, computed once."""
        if self._candidates is None or self._candidates[0] != ts_s:
            self._candidates = (ts_s, tuple(candidate_segments(self.log, self.u, self.y, ts_s)))
            self.computed["candidates"] += 1
        return self._candidates[1]

    def holding(self, ts_s: float) -> tuple:
        """``holding_interval(log, with_landing=True)`` on the candidates at ``ts_s``, computed once."""
        if self._holding is None or self._holding[0] != ts_s:
            self._holding = (ts_s, holding_interval(self.log, with_landing=True, u_ch=self.u, y_ch=self.y,
                                                    ts_s=ts_s, candidates=self.candidates(ts_s)))
            self.computed["holding"] += 1
        return self._holding[1]

    def piece(self, a: float, b: float, ts_s: float) -> Piece | None:
        """Both channels on one grid at ``ts_s`` over ``[a, b]`` (None if too few samples), made once.

        The samples from ``2 ts_s`` either side are anti-aliased (:func:`_antialias`)
        and resampled (:func:`logtool.channels.resample`), then cut to ``[a, b]``.
        """
        key = (a, b, ts_s)
        if key not in self._pieces:
            self._pieces[key] = self._make_piece(a, b, ts_s)
            self.computed["piece"] += 1
        return self._pieces[key]

    def _make_piece(self, a: float, b: float, ts_s: float) -> Piece | None:
        u_ch, y_ch = self.u, self.y
        ok_u = np.isfinite(u_ch.values) & np.isfinite(u_ch.t_s)
        ok_y = np.isfinite(y_ch.values) & np.isfinite(y_ch.t_s)
        su = (u_ch.t_s >= a - 2 * ts_s) & (u_ch.t_s <= b + 2 * ts_s) & ok_u
        sy = (y_ch.t_s >= a - 2 * ts_s) & (y_ch.t_s <= b + 2 * ts_s) & ok_y
        if su.sum() < 2 or sy.sum() < 2:
            return None
        cu = _channels.Channel("u", u_ch.source, u_ch.unit, u_ch.t_s[su], _antialias(u_ch.t_s[su], u_ch.values[su], ts_s))
        cy = _channels.Channel("y", y_ch.source, y_ch.unit, y_ch.t_s[sy], _antialias(y_ch.t_s[sy], y_ch.values[sy], ts_s))
        try:
            df = _channels.resample([cu, cy], ts_s)
        except ChannelError:
            return None
        df = df[(df["t_s"] >= a - 1e-9) & (df["t_s"] <= b + 1e-9)]
        if len(df) < 2:
            return None
        return Piece(df["t_s"].to_numpy(), df["u"].to_numpy(), df["y"].to_numpy())

    def releases(self) -> list:
        """The log's load releases (:func:`logtool.events.load_releases`).

        None when the log has no load channel of its own; a load channel named
        (``load_channel``) that the log does not have is a :class:`ChannelError`.
        """
        if self._releases is None:
            self.computed["releases"] += 1
            try:
                self._releases = list(_events.load_releases(self.log, load_channel=self.key[2]))
            except ChannelError:
                if self.key[2] is not None:
                    raise
                self._releases = []
        return self._releases


# ---------------------------------------------------------------------- segments
def landing_start_s(t: np.ndarray, u: np.ndarray, t_end_s: float) -> float | None:
    """Start of the landing descent that ends at ``t_end_s`` (the airborne end), or None.

    The command ``u`` (altitude target, m) is smoothed over 1 s; its rate over
    1 s must fall below ``-LANDING_RATE_M_S`` somewhere in the last
    ``LANDING_END_S`` before ``t_end_s`` (on the ground the target stops
    moving, so the descent may end a few seconds before the land detector
    fires).  From there back, the descent lasts while the rate stays below
    half that; it must drop by ``LANDING_DROP_M`` in all.  Short pilot
    nudges (0.3-0.5 m) are not landings.
    """
    ok = np.isfinite(t) & np.isfinite(u) & (t <= t_end_s)
    t, u = t[ok], u[ok]
    if t.size < 10:
        return None
    dt = median_interval_s(t)
    if not dt > 0:
        return None
    w = max(1, int(round(1.0 / dt)))
    su = _moving_average(u, w)
    rate = np.full(su.size, 0.0)
    rate[w:] = (su[w:] - su[:-w]) / (w * dt)  # rate over the second ending at each sample
    falling = np.flatnonzero((rate < -LANDING_RATE_M_S) & (t >= t_end_s - LANDING_END_S))
    if not falling.size:
        return None
    k_end = int(falling[-1])
    k = k_end
    while k > 0 and rate[k - 1] < -0.5 * LANDING_RATE_M_S:
        k -= 1
    k0 = max(0, k - w)  # the rate at k covers the second before it
    if su[k0] - su[k_end] < LANDING_DROP_M:
        return None
    return float(t[k0])


@dataclass(frozen=True)
class Candidate:
    """One airborne stretch in one kind of flight mode, and what it offers for identification.

    ``kind``: ``altitude-hold`` (the controller holds the altitude command),
    ``manual-throttle`` (the pilot's throttle drives the vehicle) or ``other``.
    ``stretch`` is the airborne mode run, ``t_start_s``/``t_end_s`` what is
    left of it after the margins (empty when they eat it); ``status`` is ``used``,
    ``usable`` (passes every check, a longer one is used) or ``rejected``,
    with the ``reason``.
    """

    t_start_s: float
    t_end_s: float
    modes: str
    kind: str
    offers: str
    status: str
    reason: str
    airborne: tuple = ()
    landing_t_s: float | None = None
    #: the airborne mode run itself, before the margins
    stretch: tuple = (math.nan, math.nan)

    @property
    def duration_s(self) -> float:
        return max(0.0, self.t_end_s - self.t_start_s)

    def to_dict(self) -> dict:
        return {"stretch_start_s": self.stretch[0], "stretch_end_s": self.stretch[1],
                "t_start_s": self.t_start_s, "t_end_s": self.t_end_s, "duration_s": self.duration_s,
                "modes": self.modes, "kind": self.kind, "offers": self.offers, "status": self.status,
                "reason": self.reason}

    def with_status(self, status: str, reason: str) -> "Candidate":
        import dataclasses

        return dataclasses.replace(self, status=status, reason=reason)


def mode_kind(mode: str) -> str:
    """``altitude-hold``, ``manual-throttle`` or ``other`` for an ArduCopter mode name."""
    m = mode.upper()
    if m in HOLDING_MODES:
        return "altitude-hold"
    if m in MANUAL_MODES:
        return "manual-throttle"
    return "other"


def is_throttle_input(source: str) -> bool:
    """Whether ``source`` (a channel's ``MESSAGE.Field``) is a throttle: the manual-throttle input."""
    return source in THROTTLE_SOURCES or source.startswith("RCIN.") or source.startswith("RCOU.")


def _mode_runs(log, air) -> list[tuple[float, float, str]]:
    """Airborne stretches cut at mode changes: ``(t0, t1, mode)``, merged per kind across short breaks."""
    modes = _events.mode_changes(log)
    runs = []
    for seg in air:
        cuts = [(m.t_s, m.mode.upper()) for m in modes if seg.t_start_s < m.t_s < seg.t_end_s]
        before = [m.mode.upper() for m in modes if m.t_s <= seg.t_start_s]
        cur = before[-1] if before else "UNKNOWN"
        t0 = seg.t_start_s
        for t, name in cuts:
            if t > t0:
                runs.append([t0, t, cur, seg])
            t0, cur = t, name
        if seg.t_end_s > t0:
            runs.append([t0, seg.t_end_s, cur, seg])
    merged: list[list] = []
    for a, b, name, seg in runs:
        if merged and mode_kind(merged[-1][2].split("+")[0]) == mode_kind(name) and a - merged[-1][1] < MERGE_GAP_S:
            merged[-1][1] = b
            if name not in merged[-1][2].split("+"):
                merged[-1][2] += "+" + name
            merged[-1][4].append(seg)
        else:
            merged.append([a, b, name, seg, [seg]])
    return [(a, b, names, segs) for a, b, names, _, segs in merged]


def candidate_segments(log, u_ch, y_ch, ts_s: float) -> list[Candidate]:
    """Every airborne stretch of ``log`` in every mode, checked for identification from ``u_ch`` to ``y_ch``.

    A stretch is the airborne time (:func:`logtool.events.airborne_intervals`,
    debounced) in one kind of mode (:func:`mode_kind`; runs of the same kind
    closer than :data:`MERGE_GAP_S` are one), less :data:`TAKEOFF_MARGIN_S`
    after take-off, :data:`LANDING_MARGIN_S` before landing and
    :data:`MODE_MARGIN_S` at mode changes.  A stretch that contains a
    logging gap of either channel (:func:`_bad_spans`) is rejected and its
    parts either side of the gap are judged on their own.  Checks, in order:
    the kind of mode fits the input (an altitude command needs an
    altitude-holding mode; a throttle input a manual-throttle one); at least
    :data:`MIN_CANDIDATE_S` long; the input does not copy the output (some
    firmware logged ``CTUN.DAlt`` equal to ``CTUN.Alt``); the command moves
    (something is left after :func:`trim_quiet`: the excitation condition,
    seed section 3.1.5).  The longest stretch that passes is ``used``.
    """
    air = _events.airborne_intervals(log)
    throttle = is_throttle_input(u_ch.source)
    has_pscd = "PSCD" in log
    try:
        cmd = _channels.get(log, "desired_altitude")
        cmd_t, cmd_u = cmd.t_s, cmd.values
    except ChannelError:
        cmd_t = cmd_u = None
    gaps = []
    for a, b in sorted(_bad_spans(u_ch, ts_s)[0] + _bad_spans(y_ch, ts_s)[0]):
        if gaps and a <= gaps[-1][1]:  # the same gap seen in both channels
            gaps[-1] = (gaps[-1][0], max(gaps[-1][1], b))
        else:
            gaps.append((a, b))
    out: list[Candidate] = []

    def offers(kind: str) -> str:
        if kind == "altitude-hold":
            return "altitude command CTUN.DAlt -> altitude" + (
                "; also the position controller's PSCD.TPD -> PSCD.PD (down)" if has_pscd else "")
        if kind == "manual-throttle":
            return "throttle CTUN.ThO -> climb rate CTUN.CRt (altitude integrates it: an integrating plant)"
        return "nothing: the command is neither an altitude target nor the pilot's throttle"

    for a, b, names, segs in _mode_runs(log, air):
        first, last = segs[0], segs[-1]
        lo = max(first.t_start_s + TAKEOFF_MARGIN_S, a + (MODE_MARGIN_S if a > first.t_start_s else 0.0))
        hi = min(last.t_end_s - LANDING_MARGIN_S, b - (MODE_MARGIN_S if b < last.t_end_s else 0.0))
        kind = mode_kind(names.split("+")[0])
        t_land = None
        if cmd_t is not None and kind == "altitude-hold":
            t_land = landing_start_s(cmd_t, cmd_u, last.t_end_s)
            if t_land is not None and not lo < t_land < hi:
                t_land = None
        base = Candidate(lo, max(lo, hi), names, kind, offers(kind), "rejected", "", (first.t_start_s, last.t_end_s),
                         t_land, (a, b))
        inside = [g for g in gaps if g[1] > lo and g[0] < hi]
        if inside and hi > lo:
            g = max(inside, key=lambda g: g[1] - g[0])
            out.append(base.with_status(
                "rejected", f"contains a {g[1] - g[0]:.1f}-s logging gap at {g[0]:.1f} s"
                + (f" (and {len(inside) - 1} more)" if len(inside) > 1 else "") + "; its parts are judged apart"))
            for pa, pb in _cut([(lo, hi)], inside):
                part = Candidate(pa, pb, names, kind, base.offers, "rejected", "", base.airborne,
                                 t_land if t_land is not None and pa < t_land < pb else None, (pa, pb))
                out.append(_judge(part, u_ch, y_ch, throttle))
        else:
            out.append(_judge(base, u_ch, y_ch, throttle))
    usable = [c for c in out if c.status == "usable"]
    if usable:
        best = max(usable, key=lambda c: c.duration_s)
        out = [c.with_status("used", "the longest usable stretch") if c is best else
               c.with_status("usable", f"usable; the longer {best.modes} {best.t_start_s:.1f}-{best.t_end_s:.1f} s "
                                       "is used") if c.status == "usable" else c for c in out]
    return out


def _judge(c: Candidate, u_ch, y_ch, throttle: bool) -> Candidate:
    """``c`` with its status: the first check it fails, or ``usable``."""
    if c.kind == "other":
        return c.with_status("rejected", f"{c.modes}: not an altitude-holding or manual-throttle mode")
    if c.kind == "manual-throttle" and not throttle:
        return c.with_status(
            "rejected", f"manual throttle ({c.modes}): the pilot's throttle is the input here, not "
            f"{u_ch.source}; its thrust loop (throttle -> acceleration) is the model file's `loops` entry "
            "`thrust`, not a replay plant")
    if c.kind == "altitude-hold" and throttle:
        return c.with_status(
            "rejected", f"altitude held by the controller ({c.modes}): the throttle {u_ch.source} is its "
            "output, not a free input; give `input` CTUN.DAlt `output` altitude")
    if c.duration_s < MIN_CANDIDATE_S:
        return c.with_status("rejected", f"too short: {c.duration_s:.1f} s after the margins "
                                         f"(at least {MIN_CANDIDATE_S:g} s)")
    su = (u_ch.t_s >= c.t_start_s) & (u_ch.t_s <= c.t_end_s) & np.isfinite(u_ch.values)
    sy = (y_ch.t_s >= c.t_start_s) & (y_ch.t_s <= c.t_end_s) & np.isfinite(y_ch.values)
    if su.sum() < 2 or sy.sum() < 2:
        return c.with_status("rejected", f"no {u_ch.source} or {y_ch.source} samples")
    tu, uu = u_ch.t_s[su], u_ch.values[su]
    diff = float(np.max(np.abs(uu - np.interp(tu, y_ch.t_s[sy], y_ch.values[sy]))))
    if diff <= COPY_TOL * max(1.0, float(np.max(np.abs(uu)))):
        return c.with_status(
            "rejected", f"the input copies the output: max |{u_ch.source} - {y_ch.source}| = {diff:.2g} "
            f"{u_ch.unit} (in this firmware it is not the target)")
    moved = float(np.ptp(uu))
    if u_ch.unit == "m" and (moved <= QUIET_BAND_M or not trim_quiet(c.t_start_s, c.t_end_s, tu, uu)):
        return c.with_status(
            "rejected", f"no command movement: {u_ch.source} moves {moved:.2g} m in all and stays within "
            f"{QUIET_BAND_M:g} m but for pieces under {MIN_PIECE_S:g} s (no excitation, seed section 3.1.5)")
    if u_ch.unit != "m" and moved <= QUIET_BAND_THROTTLE:
        return c.with_status("rejected", f"no command movement: {u_ch.source} moves {moved:.2g} in all "
                                         "(no excitation, seed section 3.1.5)")
    return c.with_status("usable", "usable")


def holding_interval(log, with_landing: bool = False, u_ch=None, y_ch=None, ts_s: float | None = None,
                     candidates=None) -> tuple:
    """The stretch to identify from: the ``used`` one of :func:`candidate_segments`.

    Returns ``(t0_s, t1_s, description, candidates)``, and with
    ``with_landing`` also the start of the landing descent inside it (None if
    none is found), before ``candidates``.  When none is usable the
    :class:`IdentificationError` says why for the best candidate and what
    the user can do.
    """
    if u_ch is None:
        u_ch = _channels.get(log, "desired_altitude")
    if y_ch is None:
        y_ch = _channels.get(log, "altitude")
    if ts_s is None:
        ts_s = median_interval_s(y_ch.t_s) if y_ch.t_s.size > 1 else 0.1
    cands = list(candidates) if candidates is not None else candidate_segments(log, u_ch, y_ch, ts_s)
    used = [c for c in cands if c.status == "used"]
    if not used:
        raise IdentificationError(no_segment_reason(log, cands))
    c = used[0]
    a, b = c.airborne
    land_note = f"; landing descent from {c.landing_t_s:.1f} s (left out of the release models)" \
        if c.landing_t_s is not None else ""
    desc = (f"{c.modes} while airborne {a:.1f}-{b:.1f} s, minus {TAKEOFF_MARGIN_S:g} s after take-off, "
            f"{LANDING_MARGIN_S:g} s before landing, {MODE_MARGIN_S:g} s at mode changes{land_note}")
    out = (c.t_start_s, c.t_end_s, desc, c.landing_t_s, tuple(cands))
    return out if with_landing else (out[0], out[1], out[2], out[4])


#: the reasons an altitude-holding stretch is rejected for that no stretch given by hand (``t_from``/``t_to``) mends
NO_SEGMENT_HELPS = ("no command movement", "too short", "the input copies the output")


def no_segment_reason(log, cands) -> str:
    """The one line for a log with no usable stretch: the best candidate's reason and what to do."""
    name = Path(str(log.path)).name
    if not cands:
        span, dur = "", math.inf
        if log.t_start_s is not None and log.t_end_s is not None:
            dur = log.t_end_s - log.t_start_s
            span = f" in its {dur:.1f} s of data ({log.t_start_s:.1f}-{log.t_end_s:.1f} s)"
        if dur < MIN_CANDIDATE_S:  # no stretch of it could be given: --from/--to would lead nowhere
            return (f"{name}: no airborne interval found{span} (no take-off in the log); shorter than the "
                    f"{MIN_CANDIDATE_S:g} s a segment needs: no remedy in this log")
        return f"{name}: no airborne interval found{span} (no take-off in the log); give `t_from`/`t_to`"
    # the best near miss: a stretch of a holding or manual mode, not a gap's whole, the longest
    best = min(cands, key=lambda c: (c.kind == "other", c.reason.startswith("contains"), -c.duration_s))
    if best.reason.startswith("manual throttle") and not any(c.kind == "altitude-hold" for c in cands):
        # no altitude-holding flight at all: no stretch or input gives the altitude-command model
        return (f"{name}: no usable segment in {len(cands)} candidate(s); the best, {best.modes} "
                f"{best.t_start_s:.1f}-{best.t_end_s:.1f} s: {best.reason}; no altitude-holding flight in the log: "
                "no remedy in this log")
    head = (f"{name}: no usable segment in {len(cands)} candidate(s); the best, {best.modes} "
            f"{best.t_start_s:.1f}-{best.t_end_s:.1f} s: {best.reason}")
    holds = [c for c in cands if c.kind == "altitude-hold"]
    if holds and all(c.reason.startswith(NO_SEGMENT_HELPS) for c in holds):
        # every altitude-holding stretch is too short, still or its command a copy of the altitude: no stretch
        # given by hand does better; only another altitude command would, where the log has one
        copy = next((c for c in holds if c.reason.startswith("the input copies the output")), None)
        if copy is not None and "PSCD" in log and "PSCD.TPD" not in copy.reason:
            return (f"{head}; {copy.modes} {copy.t_start_s:.1f}-{copy.t_end_s:.1f} s: {copy.reason}; give `input` "
                    "PSCD.TPD `output` PSCD.PD (the position controller's target and altitude, logged)")
        why = ("no altitude-holding stretch has a command that moves for long enough" if copy is None else
               "the altitude command copies the altitude and no other is logged (PSCD)")
        return f"{head}; {why}: no remedy in this log (a new flight with steps of the altitude command)"
    hint = "give a segment with `t_from`/`t_to`" + ("" if "`input`" in best.reason else " or another input with `input`")
    return f"{head}; or {hint}"


def quiet_stretches(t: np.ndarray, u: np.ndarray, band_m: float = QUIET_BAND_M, min_s: float = QUIET_MIN_S):
    """Stretches ``[(t0, t1)]`` where ``u`` stays within ``+-band_m/2`` of its running start for ``>= min_s``."""
    out = []
    n = t.size
    t, u = t.tolist(), u.tolist()  # Python floats: the scan below is 5x faster than on numpy scalars
    i = 0
    while i < n:
        j = i
        lo = hi = u[i]
        while j + 1 < n:  # the range grows only at a new low or a new high (a NaN is neither)
            v = u[j + 1]
            if v < lo:
                if hi - v > band_m:
                    break
                lo = v
            elif v > hi:
                if v - lo > band_m:
                    break
                hi = v
            j += 1
        if t[j] - t[i] >= min_s:
            out.append((t[i], t[j]))
        i = j + 1
    return out


def trim_quiet(t0: float, t1: float, t: np.ndarray, u: np.ndarray) -> list[tuple[float, float]]:
    """``[t0, t1]`` minus the quiet stretches of the command (keeping SETTLE_S after, LEAD_S before)."""
    sel = (t >= t0) & (t <= t1)
    tq, uq = t[sel], u[sel]
    if tq.size < 2:
        return [(t0, t1)]
    cuts = []
    for a, b in quiet_stretches(tq, uq):
        ca = a + SETTLE_S if a > tq[0] + 1e-9 else a
        cb = b - LEAD_S if b < tq[-1] - 1e-9 else b
        if cb > ca:
            cuts.append((ca, cb))
    keep = []
    cur = t0
    for a, b in cuts:
        if a > cur:
            keep.append((cur, a))
        cur = max(cur, b)
    if t1 > cur:
        keep.append((cur, t1))
    return [(a, b) for a, b in keep if b - a >= MIN_PIECE_S]


# ---------------------------------------------------------------------- building
def _antialias(t: np.ndarray, v: np.ndarray, ts_s: float) -> np.ndarray:
    """Moving average over one new sample time when resampling coarser than the log.

    Interpolating a 25 Hz signal at 5 Hz would alias its noise; a boxcar of
    width ``ts_s`` (the average a zero-order-hold sample stands for) is the
    simplest filter that does not. Logged at the target rate or faster than
    1.5x it: untouched.
    """
    if t.size < 3:
        return v
    dt = median_interval_s(t)
    k = int(round(ts_s / dt)) if dt > 0 else 1
    if k < 2 or ts_s < 1.5 * dt:
        return v
    return _moving_average(v, k)


def _moving_average(v: np.ndarray, k: int) -> np.ndarray:
    """Centred mean over ``k`` samples, the ends padded with the first and last values."""
    pad = np.concatenate((np.full(k // 2, v[0]), v, np.full(k - 1 - k // 2, v[-1])))
    return np.convolve(pad, np.ones(k) / k, mode="valid")


def _bad_spans(ch, ts_s: float) -> tuple[list[tuple[float, float]], int]:
    """Time spans with no usable data in ``ch`` (NaN samples, gaps) and the number of NaNs."""
    t, v = ch.t_s, ch.values
    ok = np.isfinite(t) & np.isfinite(v)
    n_bad = int(np.sum(~ok))
    tt = t[ok]
    spans = []
    if tt.size >= 2:
        dt = np.diff(tt)
        med = float(np.median(dt))
        lim = GAP_FACTOR * max(med, ts_s)
        for k in np.flatnonzero(dt > lim):
            spans.append((float(tt[k]), float(tt[k + 1])))
    return spans, n_bad


def _cut(intervals, bad):
    out = list(intervals)
    for a, b in bad:
        nxt = []
        for lo, hi in out:
            if b <= lo or a >= hi:
                nxt.append((lo, hi))
                continue
            if a > lo:
                nxt.append((lo, a))
            if b < hi:
                nxt.append((b, hi))
        out = nxt
    return out


@dataclass
class _Built:
    """What :func:`build` has gathered over the logs so far."""

    pieces: list = field(default_factory=list)
    log_info: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    choices: list = field(default_factory=list)
    cands: list = field(default_factory=list)
    lost: list = field(default_factory=list)
    hold: tuple | None = None
    landing: float | None = None
    in_name: str | None = None
    out_name: str | None = None


def _sample_time(src: LogSource, ts_s: float | None) -> float:
    """``ts_s``, or the log's own median output interval when None; refused finer than the log's."""
    y_ch = src.y
    ok = np.isfinite(y_ch.t_s)
    log_dt = float(np.round(median_interval_s(y_ch.t_s[ok]), 6)) if ok.sum() > 1 else math.nan
    if ts_s is None:
        if not log_dt > 0:
            raise IdentificationError(f"{src.path}: cannot infer a sample time from {y_ch.source}")
        return log_dt
    if log_dt > 0 and ts_s < FINEST_TS_FRACTION * log_dt:
        # resampling finer than the log only interpolates between samples: the extra
        # "samples" carry no information and make the regressors nearly collinear
        raise ConfigError(
            f"`ts_s` {ts_s:g}: finer than {src.path.name}'s own sample interval of {y_ch.source} "
            f"({log_dt:g} s); expected `ts_s` >= {log_dt:g} s"
        )
    return ts_s


def _given_interval(src: LogSource, acc: _Built, t_from, t_to, ts_s: float, t_lo: float, t_hi: float) -> list:
    """The segment given by ``t_from``/``t_to``, inside the log's data."""
    a = t_lo if t_from is None or t_from == -math.inf else float(t_from)
    b = t_hi if t_to is None or t_to == math.inf else float(t_to)
    if a < t_lo - ts_s or b > t_hi + ts_s or a >= t_hi or b <= t_lo:
        raise IdentificationError(
            f"segment {a:g}-{b:g} s is outside the log {src.path.name}, whose {acc.in_name} and "
            f"{acc.out_name} cover {t_lo:.2f}-{t_hi:.2f} s"
        )
    intervals = [(max(a, t_lo), min(b, t_hi))]
    acc.choices.append(f"{src.path.name}: {intervals[0][0]:.1f}-{intervals[0][1]:.1f} s (given)")
    return intervals


def _automatic_intervals(src: LogSource, acc: _Built, ts_s: float, trim: bool, t_lo: float, t_hi: float) -> list:
    """The holding interval of the log (:meth:`LogSource.holding`), its quiet stretches cut when ``trim``."""
    try:
        a, b, desc, t_land, _ = src.holding(ts_s)
    except IdentificationError as exc:
        exc.candidates = list(acc.cands)  # the table the CLI prints beside the one error line
        raise
    if acc.landing is None and t_land is not None:
        acc.landing = t_land
    a, b = max(a, t_lo), min(b, t_hi)
    acc.hold = (a, b)
    extra = ""
    intervals = [(a, b)]
    if trim:
        u_ch = src.u
        ok = np.isfinite(u_ch.values)
        intervals = trim_quiet(a, b, u_ch.t_s[ok], u_ch.values[ok])
        if not intervals:
            raise IdentificationError(
                f"{src.path.name}: the command {acc.in_name} does not move in {a:.1f}-{b:.1f} s "
                "(no excitation, seed section 3.1.5); give a segment with `t_from`/`t_to`"
            )
        kept = ", ".join(f"{x:.1f}-{y:.1f}" for x, y in intervals)
        if intervals != [(a, b)]:
            extra = (f"; quiet command stretches (within {QUIET_BAND_M:g} m for > {QUIET_MIN_S:g} s) cut out, "
                     f"kept {kept} s")
    acc.choices.append(f"{src.path.name}: automatic {a:.1f}-{b:.1f} s ({desc}){extra}")
    return intervals


def _cut_bad(src: LogSource, acc: _Built, intervals: list, ts_s: float) -> list:
    """``intervals`` split at the logging gaps and NaN samples of either channel (refused when too many)."""
    name = src.path.name
    bad_u, nan_u = _bad_spans(src.u, ts_s)
    bad_y, nan_y = _bad_spans(src.y, ts_s)
    n_bad = nan_u + nan_y
    if n_bad:
        frac = n_bad / max(src.u.values.size + src.y.values.size, 1)
        if frac > MAX_BAD_FRACTION:
            raise IdentificationError(
                f"{name}: {n_bad} NaN samples in {acc.in_name}/{acc.out_name} "
                f"({100 * frac:.0f}% of the data, more than {100 * MAX_BAD_FRACTION:.0f}% allowed)"
            )
        acc.notes.append(f"{name}: dropped {n_bad} NaN samples of {acc.in_name}/{acc.out_name}")
    gaps = bad_u + bad_y
    if gaps:
        inside = [g for g in gaps if g[1] > intervals[0][0] and g[0] < intervals[-1][1]]
        if inside:
            acc.notes.append(
                f"{name}: {len(inside)} gap(s) in the data "
                + ", ".join(f"{x:.1f}-{y:.1f} s" for x, y in inside[:5])
                + ": segments split there"
            )
    return _cut(intervals, gaps)


def _cut_releases(src: LogSource, acc: _Built, intervals: list) -> list:
    """``intervals`` without the load-release transients (pieces shorter than ``MIN_PIECE_S`` dropped)."""
    cut = [(float(r.t_s) - RELEASE_BEFORE_S, float(r.t_s) + RELEASE_AFTER_S) for r in src.releases()]
    hit = [c for c in cut if any(c[1] > a and c[0] < b for a, b in intervals)]
    if not hit:
        return intervals
    acc.notes.append(
        f"{src.path.name}: load release transient(s) "
        + ", ".join(f"{x:.1f}-{y:.1f} s" for x, y in hit)
        + " left out (a disturbance the command does not explain)"
    )
    return [(a, b) for a, b in _cut(intervals, hit) if b - a >= MIN_PIECE_S]


def _build_one(src: LogSource, acc: _Built, ts_s: float | None, t_from, t_to, trim: bool,
               exclude_releases: bool) -> float:
    """Add the pieces of one log to ``acc``; returns the sample time (the first log's when not given)."""
    explicit = t_from is not None or t_to is not None
    acc.log_info.append(dict(src.info))
    if src.altitude_note:
        acc.notes.append(f"{src.path.name}: {src.altitude_note}")
    u_ch, y_ch = src.u, src.y
    acc.in_name, acc.out_name = u_ch.source, y_ch.source
    ts_s = _sample_time(src, ts_s)
    t_lo = max(float(np.nanmin(u_ch.t_s)), float(np.nanmin(y_ch.t_s)))
    t_hi = min(float(np.nanmax(u_ch.t_s)), float(np.nanmax(y_ch.t_s)))
    try:
        for c in src.candidates(ts_s):
            if explicit and c.status == "used":  # the given segment is used, not this one
                c = c.with_status("usable", "usable; the segment given with `t_from`/`t_to` is used")
            acc.cands.append(dict(c.to_dict(), log=src.path.name))
    except LogtoolError:
        if not explicit:
            raise
    if explicit:
        intervals = _given_interval(src, acc, t_from, t_to, ts_s, t_lo, t_hi)
    else:
        intervals = _automatic_intervals(src, acc, ts_s, trim, t_lo, t_hi)
    before_cuts = list(intervals)
    intervals = _cut_bad(src, acc, intervals, ts_s)
    if exclude_releases and not explicit:
        intervals = _cut_releases(src, acc, intervals)
    n_before = len(acc.pieces)
    for a, b in intervals:
        piece = src.piece(a, b, ts_s)
        if piece is not None:
            acc.pieces.append(piece)
    if len(acc.pieces) == n_before:
        acc.lost.append(f"{src.path.name} {', '.join(f'{x:.1f}-{y:.1f}' for x, y in before_cuts)} s")
    return ts_s


def build(
    logs,
    input: str | None = DEFAULT_INPUT,
    output: str | None = None,
    ts_s: float | None = None,
    t_from: float | None = None,
    t_to: float | None = None,
    trim: bool = True,
    exclude_releases: bool = True,
    load_channel: str | None = None,
) -> IdData:
    """Identification data from one or more logs (merged as separate experiments).

    Parameters
    ----------
    logs : Log or :class:`LogSource`, or a list of them
        Logs already read (:func:`logtool.io.read_log`).
    input, output : str
        ``MESSAGE.Field`` or a channel name of :mod:`logtool.channels`
        (default input ``CTUN.DAlt``, default output the ``altitude`` channel).
    ts_s : float, optional
        Sample time (default: median interval of the first log's output).
    t_from, t_to : float, optional
        Explicit segment (seconds since boot); otherwise chosen automatically.
    trim : bool
        Cut quiet stretches of the command out of the automatic segment.
    exclude_releases : bool
        Leave out ``RELEASE_BEFORE_S`` before to ``RELEASE_AFTER_S`` after each
        load release (automatic segment only): the altitude jump is a
        disturbance, not a response to the command.
    """
    if not isinstance(logs, (list, tuple)):
        logs = [logs]
    if ts_s is not None:
        sample_time(ts_s, "`ts_s`", sep=" ", parse=False)
    if t_from is not None and t_to is not None and t_to <= t_from:
        raise ConfigError(f"segment `t_from` {t_from} `t_to` {t_to}: expected from < to")
    acc = _Built()
    for item in logs:
        src = item
        if not isinstance(src, LogSource) or src.key != (input, output, load_channel):
            src = (LogSource(item.log, input, output, load_channel, item.info["sha256"]) if isinstance(item, LogSource)
                   else LogSource(item, input, output, load_channel))
        ts_s = _build_one(src, acc, ts_s, t_from, t_to, trim, exclude_releases)
    if not acc.pieces:
        raise IdentificationError(
            f"no data left in the segment ({'; '.join(acc.lost)}) after cutting out logging gaps, NaN samples "
            f"and load-release transients (pieces under {MIN_PIECE_S:g} s are dropped); give `t_from`/`t_to`")
    return IdData(
        pieces=tuple(acc.pieces),
        ts_s=float(ts_s),
        input=acc.in_name,
        output=acc.out_name,
        logs=tuple(acc.log_info),
        segment_choice="; ".join(acc.choices),
        notes=tuple(acc.notes),
        hold_interval=acc.hold,
        landing_t_s=acc.landing,
        candidates=tuple(acc.cands),
    )


def split(data: IdData, fraction: float = 2.0 / 3.0) -> tuple[IdData, IdData]:
    """Estimation part (first ``fraction`` of the samples) and validation part (the rest)."""
    if not 0 < fraction < 1:
        raise ConfigError(f"estimation fraction {fraction!r}: expected 0 < fraction < 1")
    n_est = int(round(fraction * data.n))
    est, val = [], []
    seen = 0
    for p in data.pieces:
        k = min(max(n_est - seen, 0), len(p))
        if k > 0:
            est.append(Piece(p.t_s[:k], p.u[:k], p.y[:k]))
        if k < len(p):
            val.append(Piece(p.t_s[k:], p.u[k:], p.y[k:]))
        seen += len(p)
    return data.with_pieces(est), data.with_pieces(val)


def window(data: IdData, t0: float, t1: float) -> IdData:
    """The part of ``data`` with ``t0 <= t <= t1``."""
    out = []
    for p in data.pieces:
        s = (p.t_s >= t0) & (p.t_s <= t1)
        if s.sum() >= 2:
            out.append(Piece(p.t_s[s], p.u[s], p.y[s]))
    return data.with_pieces(out)


def apply_offset(pairs, mode: str):
    """Shift (u, y) pairs for an offset mode; returns ``(pairs, (m_u, m_y), constant)``.

    The model fitted on the shifted data, with ``constant`` as its constant
    term flag, is mapped back to raw values by :func:`restore_offset`.
    """
    if mode not in OFFSET_MODES:
        raise ConfigError(f"offset mode {mode!r}: expected one of {', '.join(OFFSET_MODES)}")
    if mode == "segment":
        return pairs, (0.0, 0.0), "per-segment"
    if mode in ("constant", "none"):
        return pairs, (0.0, 0.0), mode == "constant"
    if mode == "common":
        c = float(pairs[0][1][0])
        return [(u - c, y - c) for u, y in pairs], (c, c), False
    mu = float(np.mean(np.concatenate([u for u, _ in pairs])))
    my = float(np.mean(np.concatenate([y for _, y in pairs])))
    return [(u - mu, y - my) for u, y in pairs], (mu, my), False


def fit_with_offset(pairs, na: int, nb: int, nk: int, ts_s: float, mode: str):
    """ARX least squares on ``pairs`` under an offset mode; returns ``(ArxFit, model on raw values)``.

    :func:`apply_offset`, :func:`logtool.sysid.arx.fit_arx` with its constant
    term flag, :func:`restore_offset`.
    """
    from .arx import fit_arx

    shifted, shift, constant = apply_offset(pairs, mode)
    fit = fit_arx(shifted, None, na=na, nb=nb, nk=nk, ts_s=ts_s, constant=constant)
    return fit, restore_offset(fit.model, shift)


def scoring(mode: str) -> dict:
    """How models fitted under an offset mode are scored and refined.

    ``score``: the ``offset`` argument of :func:`logtool.sysid.validation.score`;
    ``refine``: that of :func:`logtool.sysid.arx.refine_output_error`;
    ``static_per_segment``: whether the static baseline gets one ``c`` per segment.
    """
    if mode == "segment":
        return {"score": "initial", "refine": "initial", "static_per_segment": True}
    if mode == "constant":
        return {"score": "model", "refine": "fit", "static_per_segment": False}
    return {"score": "model", "refine": "model", "static_per_segment": False}


def restore_offset(model, shift):
    """Model on raw values from one fitted on ``u - m_u``, ``y - m_y`` (:meth:`ArxModel.shifted`)."""
    mu, my = shift
    return model.shifted(mu, my)
