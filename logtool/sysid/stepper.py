"""An ARX difference equation one sample at a time, on plain floats.

The convention of :mod:`logtool.sysid.arx`::

    y(k) = offset - a1 y(k-1) - ... - a_na y(k-na) + b1 u(k-nk) + ... + b_nb u(k-nk-nb+1)

The replay's plant (:func:`logtool.replay.loop.run_loop`) and MRAC's reference
and sensitivity models (:mod:`logtool.control.mrac`) are this stepper; a whole
record at once is :meth:`logtool.sysid.arx.ArxModel.simulate` (``scipy.signal.lfilter``),
which it follows to rounding.  Plain floats: numpy's per-call overhead would be
most of the cost of one sample of a low-order model.
"""

from __future__ import annotations


class ArxStepper:
    """One ARX model stepped sample by sample; ``switch(model)`` changes its coefficients.

    Parameters
    ----------
    model : ArxModel
        Orders, coefficients and ``offset`` (use ``model.with_offset(0.0)`` for
        deviation variables).
    y0, u0 : float
        The past outputs and inputs at the start (at rest).
    y_history, u_history : int
        Samples of history kept at least (more than the model needs lets a
        later :meth:`switch` to a higher order find real history).

    Notes
    -----
    Each sample ``k``: :meth:`output` gives ``y(k)`` from the inputs up to
    ``k - 1`` and the past outputs, and enters it into the output history;
    :meth:`push` then enters ``u(k)`` (for ``nk = 0`` it also adds the direct
    term ``b1 u(k)`` to ``y(k)``: :attr:`last` is ``y(k)`` after it).  The
    histories are kept across a switch: a vehicle's state does not jump when
    its load leaves, its dynamics do.
    """

    def __init__(self, model, y0: float = 0.0, u0: float = 0.0, y_history: int = 0, u_history: int = 0) -> None:
        self._y0, self._u0 = float(y0), float(u0)
        self.y_hist = [self._y0] * int(y_history)  # y(k-1), y(k-2), ...
        self.u_hist = [self._u0] * int(u_history)  # u(k-1), u(k-2), ...
        self.last = self._y0
        self._set(model)

    def _set(self, model) -> None:
        self.model = model
        self.a = [float(x) for x in model.a]
        b = [float(x) for x in model.b]
        nk = int(model.nk)
        self.offset = float(model.offset)
        # (b_j, index of u(k - nk - j) in u_hist) for the lags >= 1; a lag-0 term is push's
        self._lags = [(bj, nk + j - 1) for j, bj in enumerate(b) if nk + j >= 1]
        self.b0 = b[0] if nk == 0 else 0.0
        n_u = max(nk + len(b) - 1, 0)
        while len(self.y_hist) < len(self.a):
            self.y_hist.append(self.y_hist[-1] if self.y_hist else self._y0)
        while len(self.u_hist) < n_u:
            self.u_hist.append(self.u_hist[-1] if self.u_hist else self._u0)

    def switch(self, model) -> None:
        """New coefficients from ``model``, the histories kept."""
        self._set(model)

    def reset(self) -> None:
        """Back to rest at ``(y0, u0)``."""
        self.y_hist = [self._y0] * len(self.y_hist)
        self.u_hist = [self._u0] * len(self.u_hist)
        self.last = self._y0

    def output(self) -> float:
        """``y(k)`` from ``u(k-1)...`` and ``y(k-1)...``; it enters the output history."""
        out = self.offset
        yh, uh = self.y_hist, self.u_hist
        for i, ai in enumerate(self.a):
            out -= ai * yh[i]
        for bj, idx in self._lags:
            out += bj * uh[idx]
        if yh:
            yh.insert(0, out)
            yh.pop()
        self.last = out
        return out

    def push(self, u: float) -> None:
        """Enter ``u(k)`` (after :meth:`output` of the same sample)."""
        if self.b0:
            self.last += self.b0 * u
            if self.y_hist:
                self.y_hist[0] = self.last
        uh = self.u_hist
        if uh:
            uh.insert(0, u)
            uh.pop()
