"""ARX(na, nb, nk) models and their least-squares estimation (seed ch. 2, eq. 2.47-2.57).

Convention (the seed's eq. 2.56-2.57, MATLAB's ``arx``)::

    y(t) + a1 y(t-1) + ... + a_na y(t-na)
        = b1 u(t-nk) + ... + b_nb u(t-nk-nb+1) + offset + e(t)

so that ``A(q) = 1 + a1 q^-1 + ...`` and ``B(q) = q^-nk (b1 + b2 q^-1 + ...)``.
The seed's plant (eq. 2.54-2.55), ``A = 1 - 1.8 z^-1 + 0.81 z^-2``,
``B = 0.01 z^-2``, is ``ArxModel(2, 2, 1, a=(-1.8, 0.81), b=(0.0, 0.01))``.

``offset`` is the constant term of the difference equation in the units of
``y``; it lets a command-to-altitude model on raw (non-detrended) values keep
its static relation ``y = dc_gain * u + offset / A(1)``.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy import signal

from ..errors import ConfigError, IdentificationError, NumericalWarning, SchemaError
from ..numbers import integer, sample_time

#: Scaled condition number of the regressor matrix above which the input is
#: judged not persistently exciting (seed section 3.1.5) and estimation refused.
COND_REFUSE = 1e10
#: Above this the estimate is returned with a :class:`NumericalWarning`.
COND_WARN = 1e7


def _check_orders(na: int, nb: int, nk: int) -> None:
    for name, val, low in (("na", na, 0), ("nb", nb, 1), ("nk", nk, 0)):
        integer(name, val, low, sep=" = ")


@dataclass(frozen=True)
class ArxModel:
    """A discrete-time ARX model; see the module docstring for the convention.

    Parameters
    ----------
    na, nb, nk : int
        Orders of A, of B and the input delay in samples.
    a : tuple of float
        ``a1 .. a_na``.
    b : tuple of float
        ``b1 .. b_nb``.
    ts_s : float
        Sample time in seconds.
    offset : float
        Constant term of the difference equation (units of ``y``).
    """

    na: int
    nb: int
    nk: int
    a: tuple
    b: tuple
    ts_s: float = 1.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        _check_orders(self.na, self.nb, self.nk)
        object.__setattr__(self, "a", tuple(float(x) for x in self.a))
        object.__setattr__(self, "b", tuple(float(x) for x in self.b))
        object.__setattr__(self, "ts_s", float(self.ts_s))
        object.__setattr__(self, "offset", float(self.offset))
        if len(self.a) != self.na:
            raise ConfigError(f"a has {len(self.a)} coefficients, expected na = {self.na}")
        if len(self.b) != self.nb:
            raise ConfigError(f"b has {len(self.b)} coefficients, expected nb = {self.nb}")
        sample_time(self.ts_s, "ts_s", sep=" = ")

    # ------------------------------------------------------------------ polynomials
    @property
    def a_poly(self) -> np.ndarray:
        """``[1, a1, ..., a_na]`` (coefficients of z^0, z^-1, ...)."""
        return np.concatenate(([1.0], np.asarray(self.a, dtype=float)))

    @property
    def b_poly(self) -> np.ndarray:
        """``[0]*nk + [b1, ..., b_nb]`` (coefficients of z^0, z^-1, ...)."""
        return np.concatenate((np.zeros(self.nk), np.asarray(self.b, dtype=float)))

    @property
    def n_params(self) -> int:
        return self.na + self.nb

    @property
    def max_lag(self) -> int:
        """Samples of history a prediction needs: ``max(na, nk + nb - 1)``."""
        return max(self.na, self.nk + self.nb - 1)

    # ------------------------------------------------------------------ properties
    @property
    def a_at_one(self) -> float:
        """``A(1) = 1 + a1 + ... + a_na``, the static weight of the output (0 for a pole at z = 1)."""
        return float(np.sum(self.a_poly))

    @property
    def b_at_one(self) -> float:
        """``B(1) = b1 + ... + b_nb``, the static weight of the input."""
        return float(np.sum(self.b))

    @property
    def dc_gain(self) -> float:
        """Static gain ``B(1) / A(1)`` (``inf`` for a pole at z = 1)."""
        den = self.a_at_one
        num = self.b_at_one
        if den == 0.0:
            return math.copysign(math.inf, num) if num else math.nan
        return num / den

    @property
    def static_offset(self) -> float:
        """Output at zero input in steady state, ``offset / A(1)``."""
        den = self.a_at_one
        return self.offset / den if den else (0.0 if self.offset == 0 else math.inf)

    # ------------------------------------------------------------------ offsets
    def with_offset(self, offset: float) -> "ArxModel":
        """The same dynamics with the constant term of the difference equation set to ``offset``."""
        return dataclasses.replace(self, offset=float(offset))

    def with_static_offset(self, static_offset: float) -> "ArxModel":
        """The same dynamics with the output at zero input set to ``static_offset`` (offset ``= A(1) c``)."""
        return self.with_offset(float(static_offset) * self.a_at_one)

    def shifted(self, u_shift: float, y_shift: float) -> "ArxModel":
        """This model, fitted on ``u - u_shift`` and ``y - y_shift``, on the raw values.

        ``A(q) (y - m_y) = B(q) (u - m_u) + c`` is ``A(q) y = B(q) u + c + A(1) m_y - B(1) m_u``.
        """
        return self.with_offset(self.offset + float(y_shift) * self.a_at_one - float(u_shift) * self.b_at_one)

    def trimmed(self, y0: float, u0: float) -> "ArxModel":
        """The same dynamics and static gain with the offset that makes ``(u0, y0)`` an equilibrium."""
        return self.with_static_offset(float(y0) - self.dc_gain * float(u0))

    @property
    def poles(self) -> np.ndarray:
        """Roots of ``z^na A(z)`` (``numpy.roots``)."""
        if self.na == 0:
            return np.zeros(0, dtype=complex)
        return np.roots(self.a_poly).astype(complex)

    @property
    def zeros(self) -> np.ndarray:
        bb = np.trim_zeros(np.asarray(self.b, dtype=float), "f")
        return np.roots(bb).astype(complex) if bb.size > 1 else np.zeros(0, dtype=complex)

    @property
    def is_stable(self) -> bool:
        """All poles strictly inside the unit circle."""
        p = self.poles
        return bool(np.all(np.abs(p) < 1.0)) if p.size else True

    @property
    def dominant_time_constant_s(self) -> float:
        """``-ts / ln|p|`` for the pole of largest modulus (``inf`` if |p| >= 1)."""
        p = self.poles
        if p.size == 0:
            return 0.0
        r = float(np.max(np.abs(p)))
        if r >= 1.0:
            return math.inf
        if r == 0.0:
            return 0.0
        return -self.ts_s / math.log(r)

    # ------------------------------------------------------------------ simulation
    def equilibrium(self, u0: float) -> float:
        """Steady-state output for a constant input ``u0``."""
        return self.dc_gain * float(u0) + self.static_offset

    def simulate(self, u: Sequence[float], y0: Sequence[float] | float | None = None) -> np.ndarray:
        """Free-run (simulation) output for the input ``u``; no measured output is used.

        Initial conditions: with ``y0=None`` the model starts at rest at the
        equilibrium of ``u[0]`` (past inputs equal ``u[0]``); a scalar ``y0`` means
        at rest with past outputs ``y0``; an array ``y0`` gives the first
        ``len(y0)`` (>= na) outputs, e.g. the measured ones, and the run continues
        from there.  The first case is what a control engineer expects of hover data.
        """
        u = np.asarray(u, dtype=float).ravel()
        n = u.size
        if n == 0:
            return np.zeros(0)
        A, B = self.a_poly, self.b_poly
        if y0 is None or np.ndim(y0) == 0:
            if y0 is None:
                y_rest = self.equilibrium(u[0])
                if not math.isfinite(y_rest):  # integrator: no equilibrium
                    y_rest = 0.0
            else:
                y_rest = float(y0)
            start = 0
            head = np.zeros(0)
            y_past = np.full(self.na, y_rest)
        else:
            head = np.asarray(y0, dtype=float).ravel()
            if head.size < self.na:
                raise ConfigError(f"y0 has {head.size} values, expected at least na = {self.na}")
            start = min(head.size, n)
            head = head[:start]
            y_past = head[::-1][: self.na]
        # x(t) = B(q) u(t) + offset, inputs before the data equal to u[0].
        m = B.size - 1
        up = np.concatenate((np.full(m, u[0]), u))
        x = np.convolve(up, B, mode="valid")[start:] + self.offset
        if self.na:
            zi = signal.lfiltic([1.0], A, y_past)
            ys, _ = signal.lfilter([1.0], A, x, zi=zi)
        else:
            ys = x
        return np.concatenate((head, ys))

    def predict(self, u: Sequence[float], y: Sequence[float]) -> np.ndarray:
        """One-step-ahead prediction ``yhat(t | t-1)`` from measured ``y`` and ``u``.

        Samples before the start are taken equal to the first sample (the
        same at-rest assumption as :meth:`simulate`).
        """
        u = np.asarray(u, dtype=float)
        y = np.asarray(y, dtype=float)
        if u.shape != y.shape:
            raise ConfigError(f"u has {u.size} samples and y {y.size}: expected the same length")
        n = u.size
        if n == 0:
            return np.zeros(0)
        m = self.max_lag
        up = np.concatenate((np.full(m, u[0]), u))
        yp = np.concatenate((np.full(m, y[0]), y))
        out = np.full(n, self.offset)
        for i, ai in enumerate(self.a, start=1):
            out -= ai * yp[m - i : m - i + n]
        for j, bj in enumerate(self.b):
            lag = self.nk + j
            out += bj * up[m - lag : m - lag + n]
        return out

    def step_response(self, n: int) -> np.ndarray:
        """Response to a unit step at t = 0 from rest, without the offset (``n`` samples)."""
        n = int(n)
        if n < 0:
            raise ConfigError(f"n = {n}: expected a number of samples >= 0")
        return signal.lfilter(self.b_poly, self.a_poly, np.ones(n))

    # ------------------------------------------------------------------ export
    def transfer_function(self) -> tuple[np.ndarray, np.ndarray]:
        """``(num, den)`` of ``G(z) = B(z) / A(z)`` in descending powers of ``z``, the delay kept exactly.

        ``A(q) y = q^-nk B(q) u`` multiplied by ``z^N``, ``N = max(na, nk + nb - 1)``: the
        numerator is ``b1 z^(N-nk) + ... + b_nb z^(N-nk-nb+1)`` (its leading zero
        coefficients left out, so scipy has none to warn about), the denominator
        ``z^N + a1 z^(N-1) + ... + a_na z^(N-na)``, padded with zeros (poles at
        ``z = 0``) so that its degree exceeds the numerator's by at least ``nk``.
        ``control.tf(b_poly, a_poly, ts)`` instead reads both arrays as polynomials
        in ``z`` and loses ``nk - 1`` samples of delay whenever they differ in length.
        The offset is not in ``G``: ``y = G(q) u + static_offset``.
        """
        n = self.max_lag
        b = np.asarray(self.b, dtype=float)
        lead = int(np.argmax(b != 0.0)) if np.any(b != 0.0) else b.size - 1  # all-zero B: keep one 0
        num = np.concatenate((b[lead:], np.zeros(n - self.nk - self.nb + 1)))
        den = np.concatenate((self.a_poly, np.zeros(n - self.na)))
        return num, den

    def export_attributes(self) -> dict:
        """What the transfer function leaves out, for the exported object: ``ts_s``, ``nk``, the offsets."""
        return {"ts_s": self.ts_s, "nk": self.nk, "offset": self.offset, "static_offset": self.static_offset}

    def to_scipy(self):
        """This model as ``scipy.signal.dlti`` (transfer function, ``dt = ts_s``), the delay kept exactly.

        The returned object also carries :meth:`export_attributes` as attributes
        (``offset``, ``static_offset``: the model is ``y = G(q) u + static_offset``).
        """
        num, den = self.transfer_function()
        sys = signal.dlti(num, den, dt=self.ts_s)
        for k, v in self.export_attributes().items():
            setattr(sys, k, v)
        return sys

    def to_control(self, input_name: str = "u", output_name: str = "y"):
        """This model as a python-control ``TransferFunction`` (``dt = ts_s``), the delay kept exactly.

        Needs the optional ``control`` extra (``pip install logtool[control]``).  The
        signal names are python-control's ``inputs``/``outputs``, a ``.`` written ``_``
        (python-control refuses ``CTUN.DAlt``); the returned object also carries
        :meth:`export_attributes` and the names as given (``input_name``,
        ``output_name``) as attributes.
        """
        try:
            import control
        except ImportError:
            raise ConfigError("python-control is not installed: expected `pip install logtool[control]` "
                              "(or `pip install control`)") from None
        num, den = self.transfer_function()
        sys = control.tf(num, den, self.ts_s, inputs=input_name.replace(".", "_"),
                         outputs=output_name.replace(".", "_"))
        for k, v in {**self.export_attributes(), "input_name": input_name, "output_name": output_name}.items():
            setattr(sys, k, v)
        return sys

    # ------------------------------------------------------------------ I/O
    def to_dict(self) -> dict:
        return {
            "na": int(self.na),
            "nb": int(self.nb),
            "nk": int(self.nk),
            "a": [float(x) for x in self.a],
            "b": [float(x) for x in self.b],
            "ts_s": float(self.ts_s),
            "offset": float(self.offset),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "ArxModel":
        """The model of ``d`` (``na``, ``nb``, ``nk``, ``a``, ``b``, ``ts_s`` required; ``offset`` 0 when absent).

        A missing key is a :class:`~logtool.errors.SchemaError` naming it: a
        sample time is never assumed.
        """
        if not isinstance(d, dict):
            raise SchemaError(f"ARX model {d!r}: expected an object with na, nb, nk, a, b and ts_s")
        missing = [k for k in ("na", "nb", "nk", "a", "b", "ts_s") if k not in d]
        if missing:
            raise SchemaError(f"ARX model has no {', '.join(repr(k) for k in missing)}; "
                              "expected na, nb, nk, a, b and ts_s")
        try:
            return cls(
                na=int(d["na"]),
                nb=int(d["nb"]),
                nk=int(d["nk"]),
                a=tuple(d["a"]),
                b=tuple(d["b"]),
                ts_s=float(d["ts_s"]),
                offset=float(d.get("offset", 0.0) or 0.0),
            )
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"not an ARX model dictionary ({exc!r}): expected na, nb, nk, a, b, ts_s") from None


#: The seed's altitude plant, eq. 2.54-2.55 (DC gain exactly 1), at the sample time it was
#: identified at, 0.01 s (section 2.2.2, Table 3.1).  Another sample time is a re-discretisation
#: (logtool.sysid.zoh.resample_arx), never a relabelling.
SEED_PLANT = ArxModel(2, 2, 1, a=(-1.8, 0.81), b=(0.0, 0.01), ts_s=0.01)


# ---------------------------------------------------------------------- estimation
@dataclass(frozen=True)
class ArxFit:
    """Least-squares ARX estimate with its diagnostics.

    ``condition_number`` is that of the column-scaled regressor matrix;
    ``n_rows`` the number of equations used (inside segments only).
    """

    model: ArxModel
    n_rows: int
    condition_number: float
    rank: int
    residual_rms: float
    segment_offsets: tuple = ()

    def to_dict(self) -> dict:
        return {
            "model": self.model.to_dict(),
            "n_rows": int(self.n_rows),
            "condition_number": float(self.condition_number),
            "rank": int(self.rank),
            "residual_rms": float(self.residual_rms),
            "segment_offsets": [float(x) for x in self.segment_offsets],
        }

    @classmethod
    def from_dict(cls, d: dict) -> "ArxFit":
        return cls(
            model=ArxModel.from_dict(d["model"]),
            n_rows=int(d["n_rows"]),
            condition_number=float(d["condition_number"]),
            rank=int(d["rank"]),
            residual_rms=float(d["residual_rms"]),
            segment_offsets=tuple(float(x) for x in d.get("segment_offsets", ())),
        )


def _as_segments(u, y=None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Normalise ``(u, y)`` or a list of ``(u, y)`` pairs into float arrays."""
    if y is not None:
        segs = [(u, y)]
    else:
        segs = list(u)
    out = []
    for k, (uu, yy) in enumerate(segs):
        uu = np.asarray(uu, dtype=float).ravel()
        yy = np.asarray(yy, dtype=float).ravel()
        if uu.shape != yy.shape:
            raise IdentificationError(
                f"segment {k}: u has {uu.size} samples and y {yy.size}; expected the same length"
            )
        if not (np.all(np.isfinite(uu)) and np.all(np.isfinite(yy))):
            raise IdentificationError(
                f"segment {k}: {int(np.sum(~np.isfinite(uu)) + np.sum(~np.isfinite(yy)))} "
                "non-finite samples (NaN/inf); expected finite data (drop them first)"
            )
        out.append((uu, yy))
    return out


def regressors(u: np.ndarray, y: np.ndarray, na: int, nb: int, nk: int, constant: bool = False):
    """Regressor matrix ``Phi`` and target ``Y`` of one contiguous segment.

    Row for time t (t = max_lag .. N-1): ``[-y(t-1) .. -y(t-na), u(t-nk) ..
    u(t-nk-nb+1), (1)]`` (eq. 3.42 with d = nk - 1).
    """
    m = max(na, nk + nb - 1)
    n = u.size
    rows = n - m
    cols = na + nb + (1 if constant else 0)
    phi = np.empty((max(rows, 0), cols))
    if rows <= 0:
        return phi, np.zeros(0)
    for i in range(1, na + 1):
        np.negative(y[m - i : n - i], out=phi[:, i - 1])
    for j in range(nb):
        lag = nk + j
        phi[:, na + j] = u[m - lag : n - lag]
    if constant:
        phi[:, -1] = 1.0
    return phi, y[m:]


def min_samples(na: int, nb: int, nk: int, constant: bool = True) -> int:
    """Fewest samples (one segment) that give at least 2 x n_params equations.

    A square system fits the noise exactly; twice the number of parameters
    is the least that leaves degrees of freedom for a residual test.
    """
    n_par = na + nb + (1 if constant else 0)
    return max(na, nk + nb - 1) + 2 * n_par


def _stacked_regressors(segs, na: int, nb: int, nk: int, constant) -> tuple[np.ndarray, np.ndarray, int]:
    """``(Phi, Y, n_params)`` of all segments, with the constant column(s) of ``constant``.

    Regressors are built inside each segment, never across a gap; with
    ``"per-segment"`` each segment holding equations gets its own constant column.
    """
    per_seg = constant == "per-segment"
    need = min_samples(na, nb, nk, bool(constant))
    blocks = [regressors(uu, yy, na, nb, nk, constant=False) for uu, yy in segs]
    used = [k for k, (_, t) in enumerate(blocks) if t.size]
    n_const = (len(used) if per_seg else 1) if constant else 0
    n_par = na + nb + n_const
    n_rows = sum(blocks[k][1].size for k in used)
    if n_rows < 2 * n_par or not used:
        total = sum(s[0].size for s in segs)
        raise IdentificationError(
            f"{total} samples in {len(segs)} segment(s) give {n_rows} equations for ARX{na}{nb}{nk}: "
            f"need at least {need} samples in one segment ({2 * n_par} equations for {n_par} parameters)"
        )
    phi = np.concatenate([blocks[k][0] for k in used]) if len(used) > 1 else blocks[used[0]][0]
    tgt = np.concatenate([blocks[k][1] for k in used]) if len(used) > 1 else blocks[used[0]][1]
    if n_const:
        ind = np.zeros((n_rows, n_const))
        if per_seg:
            row = 0
            for j, k in enumerate(used):
                m = blocks[k][1].size
                ind[row : row + m, j] = 1.0
                row += m
        else:
            ind[:, 0] = 1.0
        phi = np.hstack((phi, ind))
    return phi, tgt, n_par


def _scaled_lstsq(phi: np.ndarray, tgt: np.ndarray, n_par: int) -> tuple[np.ndarray, int, float]:
    """``(theta, rank, scaled condition number)`` of ``Phi theta = Y`` on unit-norm columns.

    Refuses a zero column, a rank deficit or a condition number above
    :data:`COND_REFUSE`; warns above :data:`COND_WARN` (seed section 3.1.5).
    """
    scale = np.sqrt(np.einsum("ij,ij->j", phi, phi))
    if np.any(scale == 0):
        zero = [int(i) for i in np.flatnonzero(scale == 0)]
        raise IdentificationError(
            f"regressor column(s) {zero} are identically zero: the input has no excitation "
            "(seed section 3.1.5: the regressor matrix must have full rank)"
        )
    theta_s, _res, rank, sv = np.linalg.lstsq(phi / scale, tgt, rcond=None)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    if rank < n_par or cond > COND_REFUSE:
        raise IdentificationError(
            f"regressor matrix has rank {rank} of {n_par} and scaled condition number {cond:.3g} "
            f"(expected full rank and below {COND_REFUSE:.0e}): the input is not persistently "
            "exciting (seed section 3.1.5); choose a segment where the command moves"
        )
    if cond > COND_WARN:
        warnings.warn(
            f"ARX regressors are badly conditioned (scaled condition number {cond:.3g}); "
            "the estimate may be unreliable (weak excitation, section 3.1.5)",
            NumericalWarning,
            stacklevel=3,
        )
    return theta_s / scale, int(rank), cond


def fit_arx(
    u,
    y=None,
    na: int = 2,
    nb: int = 2,
    nk: int = 1,
    ts_s: float = 1.0,
    constant: bool | str = True,
) -> ArxFit:
    """Least-squares ARX estimate (eq. 3.29-3.30 in batch form) via ``numpy.linalg.lstsq``.

    Parameters
    ----------
    u, y : array_like, or ``u`` a list of ``(u, y)`` segments and ``y=None``
        Several segments are merged as MATLAB merges experiments: the
        regressors are built inside each segment and never across a gap.
    na, nb, nk : int
        Orders (default ARX221).
    constant : bool or ``"per-segment"``
        Estimate the constant term (``offset``) of the difference equation:
        one for all data (``True``), none (``False``), or one per segment
        (``"per-segment"``: each experiment keeps its own offset, as when the
        barometric zero drifts between segments; ``model.offset`` is then the
        last segment's and :attr:`ArxFit.segment_offsets` holds them all).

    Raises
    ------
    IdentificationError
        Too few samples, or a regressor matrix that is rank-deficient or too
        badly conditioned (the input is not persistently exciting, seed 3.1.5).

    Warns
    -----
    NumericalWarning
        Poor conditioning short of refusal, or an unstable estimated model.
    """
    _check_orders(na, nb, nk)
    if constant not in (True, False, "per-segment"):
        raise ConfigError(f"constant = {constant!r}: expected True, False or 'per-segment'")
    segs = _as_segments(u, y)
    per_seg = constant == "per-segment"
    phi, tgt, n_par = _stacked_regressors(segs, na, nb, nk, constant)
    n_rows = tgt.size
    theta, rank, cond = _scaled_lstsq(phi, tgt, n_par)
    resid = tgt - phi @ theta
    offsets = tuple(float(x) for x in theta[na + nb :])
    model = ArxModel(
        na,
        nb,
        nk,
        a=tuple(theta[:na]),
        b=tuple(theta[na : na + nb]),
        ts_s=ts_s,
        offset=offsets[-1] if offsets else 0.0,
    )
    if not model.is_stable:
        warnings.warn(
            f"identified ARX{na}{nb}{nk} model is unstable: pole moduli "
            f"{', '.join(f'{abs(p):.4f}' for p in model.poles)} (expected all < 1)",
            NumericalWarning,
            stacklevel=2,
        )
    return ArxFit(
        model=model,
        n_rows=int(n_rows),
        condition_number=cond,
        rank=int(rank),
        residual_rms=math.sqrt(float(resid @ resid) / n_rows),
        segment_offsets=offsets if per_seg else (),
    )


def arx(u, y=None, na: int = 2, nb: int = 2, nk: int = 1, ts_s: float = 1.0, constant: bool = True) -> ArxModel:
    """Least-squares ARX model; :func:`fit_arx` without the diagnostics."""
    return fit_arx(u, y, na=na, nb=nb, nk=nk, ts_s=ts_s, constant=constant).model


# ---------------------------------------------------------------------- output error
@dataclass(frozen=True)
class RefineResult:
    """Output-error refinement of an ARX estimate (the seed's "optimised" model, Table 2.3)."""

    model: ArxModel
    converged: bool
    improved: bool
    cost_initial: float
    cost_final: float
    nfev: int
    message: str


def refine_output_error(
    model: ArxModel,
    u,
    y=None,
    max_nfev: int = 200,
    offset: str = "fit",
    keep_dc_gain: bool = False,
    max_time_constant_s: float | None = None,
) -> RefineResult:
    """Minimise the free-run simulation error over ``a``, ``b`` (and ``offset``), from ``model``.

    ``scipy.optimize.least_squares`` on ``y - simulate(u, y0=y[:max_lag])``
    over every segment (first ``max_lag`` samples left out), i.e. an
    output-error model with the ARX structure.  Unlike the ARX equation-error
    estimate it is unbiased under white *measurement* noise, and it optimises
    what the percentage fit scores.  An unstable trial model is given a
    large constant residual so the optimiser steps back.  If the result is not
    better than ``model`` (or not stable) ``model`` is returned with
    ``improved=False``.

    ``offset``: ``"fit"`` estimates one constant term with a and b;
    ``"model"`` keeps ``model.offset``; ``"initial"`` estimates each segment's
    constant by least squares (:func:`logtool.sysid.offsets.estimated_offset`),
    as the per-segment scoring does.

    ``keep_dc_gain=True`` refines the dynamics with the static gain of
    ``model`` held (the last ``b`` follows from the others).  Use it with
    ``offset="initial"``: when each segment's level is an initial condition,
    the simulation error cannot tell a slow mode with a large gain from a
    drifting zero, and unconstrained refinement drifts to a near pole-zero
    cancellation at z = 1 (seen on the real ALT_HOLD log); the equation-error
    estimate, whose per-segment constants are separated from the gain, fixes
    the gain instead.

    ``max_time_constant_s`` (default: the longest segment's duration) bounds
    the slowest mode: a time constant longer than the data is not
    identifiable from them, and trial models beyond it are treated as unstable.
    """
    if offset not in ("fit", "model", "initial"):
        raise ConfigError(f"offset = {offset!r}: expected 'fit', 'model' or 'initial'")
    from .offsets import estimated_offset
    from scipy import optimize

    segs = _as_segments(u, y)
    m = max(model.max_lag, model.na, 1)
    segs = [s for s in segs if s[0].size > m + 1]
    if not segs:
        raise IdentificationError(f"output-error refinement needs segments longer than {m + 1} samples")
    na, nb, nk = model.na, model.nb, model.nk
    use_off = offset == "fit"

    g = model.dc_gain
    keep = bool(keep_dc_gain) and math.isfinite(g)
    nbp = nb - 1 if keep else nb

    def build(p):
        off = p[na + nbp] if use_off else model.offset
        trial = ArxModel(na, nb, nk, a=tuple(p[:na]), b=tuple(p[na : na + nbp]) + (0.0,) * (nb - nbp),
                         ts_s=model.ts_s, offset=off)
        if not keep:
            return trial
        # the last b holds the static gain: B(1) = g A(1)
        return dataclasses.replace(trial, b=trial.b[:-1] + (g * trial.a_at_one - trial.b_at_one,))

    n_res = sum(s[0].size - m for s in segs)
    scale_y = max(float(np.std(np.concatenate([s[1] for s in segs]))), 1e-12)
    big = None

    tau_max = max_time_constant_s
    if tau_max is None:
        tau_max = max(s[0].size for s in segs) * model.ts_s

    def admissible(mod):
        return mod.is_stable and mod.dominant_time_constant_s <= tau_max

    def resid(p):
        mod = build(p)
        if not admissible(mod):
            return big
        parts = []
        for uu, yy in segs:
            mm = mod
            if offset == "initial":
                mm = ArxModel(na, nb, nk, a=mod.a, b=mod.b, ts_s=mod.ts_s, offset=estimated_offset(mod, uu, yy))
            parts.append((mm.simulate(uu, y0=yy[:m]) - yy)[m:])
        r = np.concatenate(parts)
        if not np.all(np.isfinite(r)):
            return big
        return r / scale_y

    p0 = np.array(list(model.a) + list(model.b)[:nbp] + ([model.offset] if use_off else []))
    with np.errstate(all="ignore"):
        if admissible(model):
            r0 = resid(p0)
        else:
            r0 = np.full(n_res, 1e3)
        big = np.full(n_res, max(10.0 * float(np.sqrt(np.mean(r0**2))), 1e3))
        cost0 = 0.5 * float(r0 @ r0)
        try:
            res = optimize.least_squares(resid, p0, method="trf", x_scale="jac", max_nfev=max_nfev)
        except (ValueError, np.linalg.LinAlgError) as exc:
            return RefineResult(model, False, False, cost0, cost0, 0, f"refinement failed: {exc}")
    new = build(res.x)
    improved = bool(admissible(new) and res.cost < cost0)
    return RefineResult(
        model=new if improved else model,
        converged=bool(res.status > 0),
        improved=improved,
        cost_initial=cost0 * scale_y**2 * 2 / n_res,
        cost_final=(res.cost if improved else cost0) * scale_y**2 * 2 / n_res,
        nfev=int(res.nfev),
        message=str(res.message),
    )
