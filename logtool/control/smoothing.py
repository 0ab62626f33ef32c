"""Hyperbolic-tangent smoothing of the command (section 4.4.2, eq. 4.4).

The seed smooths ADMC's command with ``func(x) = 2 (0.5 + 0.5 tanh(k x))``
(eq. 4.4) "mapped to the manipulated variable scale, ... a pulse between
1000 and 2000 microseconds".  In logtool the manipulated variable is the
altitude command (``docs/replay.md``), so its *allowed range*
``[r - max_correction_m, r + max_correction_m]`` is mapped linearly onto the
1000..2000 us scale (1500 us at the reference) and back:

* normalised deviation ``x = (u - r) / max_correction_m`` in [-1, 1];
* eq. 4.4 gives ``func(k x)`` in (0, 2); the PWM is ``1000 + 500 func`` in
  (1000, 2000) us, i.e. ``1500 + 500 tanh(k x)``;
* back on the command scale: ``u_s = r + max_correction_m tanh(k x)``.

With ``k = 1`` the smoothing has unit slope at the reference (small
corrections pass unchanged) and bends large ones smoothly into the allowed
range instead of clipping them: a soft saturation that removes the hard
corners of the clipped DMC moves.  Larger ``k`` makes it more aggressive near
the reference; smaller ``k`` more gentle.
"""

from __future__ import annotations

import math

PWM_MIN_US = 1000.0
PWM_MAX_US = 2000.0


def func(x: float, k: float = 1.0) -> float:
    """Eq. 4.4: ``2 (0.5 + 0.5 tanh(k x))``, in (0, 2)."""
    return 2.0 * (0.5 + 0.5 * math.tanh(k * x))


def command_to_pwm(u_m: float, reference_m: float, span_m: float) -> float:
    """Linear map of the allowed command range ``r +/- span`` onto 1000..2000 us."""
    return 0.5 * (PWM_MIN_US + PWM_MAX_US) + 0.5 * (PWM_MAX_US - PWM_MIN_US) * (u_m - reference_m) / span_m


def pwm_to_command(pwm_us: float, reference_m: float, span_m: float) -> float:
    """Inverse of :func:`command_to_pwm`."""
    mid = 0.5 * (PWM_MIN_US + PWM_MAX_US)
    return reference_m + span_m * (pwm_us - mid) / (0.5 * (PWM_MAX_US - PWM_MIN_US))


def smooth_pwm(pwm_us: float, k: float = 1.0) -> float:
    """Eq. 4.4 on the PWM scale: ``1000 + 500 func(k x)`` with ``x`` the PWM normalised to [-1, 1]."""
    x = (pwm_us - 1500.0) / 500.0
    return PWM_MIN_US + 0.5 * (PWM_MAX_US - PWM_MIN_US) * func(x, k)


def smooth_command(u_m: float, reference_m: float, span_m: float, k: float = 1.0) -> float:
    """The smoothed command: PWM map, eq. 4.4, and back (``r + span tanh(k (u - r)/span)``)."""
    return reference_m + span_m * math.tanh(k * (u_m - reference_m) / span_m)
