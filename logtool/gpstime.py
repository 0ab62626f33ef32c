"""GPS time and UTC: the GPS week and milliseconds of the week that ArduPilot logs (``GPS.GWk``, ``GPS.GMS``).

GPS time counts from 1980-01-06 00:00:00 UTC without leap seconds; it runs
:data:`GPS_LEAP_S` (18 s, since 2017-01-01) ahead of UTC.  Logs of flights
before 2017 would need the smaller offset of their date; logtool uses 18 s for
every date (an error of at most 2 s for flights since 2012).
"""

from __future__ import annotations

import datetime as _dt

from .errors import ConfigError

GPS_EPOCH = _dt.datetime(1980, 1, 6, tzinfo=_dt.timezone.utc)
#: GPS - UTC in seconds since 2017-01-01.
GPS_LEAP_S = 18
WEEK_S = 7 * 86400


def parse_utc(text: str) -> _dt.datetime:
    """An ISO 8601 UTC time (``2026-11-02T08:30:00Z``) as an aware datetime."""
    try:
        t = _dt.datetime.fromisoformat(str(text).replace("Z", "+00:00"))
    except ValueError:
        raise ConfigError(f"utc_start = {text!r}: expected an ISO 8601 time such as 2026-11-02T08:30:00Z") from None
    if t.tzinfo is None:
        t = t.replace(tzinfo=_dt.timezone.utc)
    if t < GPS_EPOCH:
        raise ConfigError(f"utc_start = {text!r}: before the GPS epoch 1980-01-06")
    return t.astimezone(_dt.timezone.utc)


def gps_week_ms(utc: _dt.datetime) -> tuple[int, int]:
    """GPS week and milliseconds of the week of a UTC time."""
    gps_s = (utc - GPS_EPOCH).total_seconds() + GPS_LEAP_S
    week = int(gps_s // WEEK_S)
    return week, int(round((gps_s - week * WEEK_S) * 1000.0))


def utc_from_gps(week: int, ms: float) -> _dt.datetime:
    """The UTC time of a GPS week and milliseconds of the week (inverse of :func:`gps_week_ms`)."""
    return GPS_EPOCH + _dt.timedelta(seconds=week * WEEK_S + ms / 1000.0 - GPS_LEAP_S)
