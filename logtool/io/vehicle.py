"""Which kind of vehicle flew a log: ``copter``, ``plane``, ``rover``, ``sub`` or ``unknown``.

Evidence, first found wins:

1. ``VER.BU``, the firmware's build type (ArduPilot's ``APM_BUILD_DIRECTORY``:
   1 Rover, 2 ArduCopter, 3 ArduPlane, 7 ArduSub, 13 Heli), logged by 4.x;
2. the firmware string (``MSG`` / ``VER.FWS``: "ArduCopter V3.6.4", "APM:Plane ...");
3. the MAVLink ``MAV_TYPE`` of a telemetry log's ``HEARTBEAT.type``;
4. the parameters: ``Q_ENABLE`` or ``TECS_*`` (plane), ``FRAME_CLASS`` or
   ``ATC_RAT_RLL_P`` (copter), ``CRUISE_SPEED`` (rover).

Identification and replay model a multicopter's altitude loop (collective
thrust); :func:`require_multicopter` refuses the others with the reason.
"""

from __future__ import annotations

from pymavlink import mavutil

from ..errors import IdentificationError

VEHICLE_TYPES = ("copter", "plane", "rover", "sub", "unknown")
_BUILD = {1: "rover", 2: "copter", 3: "plane", 7: "sub", 13: "copter"}
_M = mavutil.mavlink
_MAV_TYPE = {
    _M.MAV_TYPE_FIXED_WING: "plane", _M.MAV_TYPE_VTOL_DUOROTOR: "plane",
    _M.MAV_TYPE_VTOL_QUADROTOR: "plane", _M.MAV_TYPE_VTOL_TILTROTOR: "plane",
    _M.MAV_TYPE_QUADROTOR: "copter", _M.MAV_TYPE_HEXAROTOR: "copter", _M.MAV_TYPE_OCTOROTOR: "copter",
    _M.MAV_TYPE_TRICOPTER: "copter", _M.MAV_TYPE_HELICOPTER: "copter", _M.MAV_TYPE_COAXIAL: "copter",
    _M.MAV_TYPE_DODECAROTOR: "copter", _M.MAV_TYPE_DECAROTOR: "copter", _M.MAV_TYPE_GENERIC_MULTIROTOR: "copter",
    _M.MAV_TYPE_GROUND_ROVER: "rover", _M.MAV_TYPE_SURFACE_BOAT: "rover", _M.MAV_TYPE_SUBMARINE: "sub",
}
_FIRMWARE_KIND = (("copter", "copter"), ("heli", "copter"), ("plane", "plane"), ("rover", "rover"),
                  ("sub", "sub"))


def _from_text(text: str) -> str | None:
    low = text.lower()
    for key, kind in _FIRMWARE_KIND:
        if key in low:
            return kind
    return None


def vehicle_type(log) -> tuple[str, str]:
    """``(type, evidence)``: one of :data:`VEHICLE_TYPES` and what it was read from."""
    if "VER" in log:
        ver = log["VER"]
        if "BU" in ver and len(ver):
            kind = _BUILD.get(int(ver["BU"].iloc[0]))
            if kind:
                return kind, f"VER.BU = {int(ver['BU'].iloc[0])}"
        if "FWS" in ver and len(ver):
            kind = _from_text(str(ver["FWS"].iloc[0]))
            if kind:
                return kind, f"firmware {str(ver['FWS'].iloc[0]).strip()!r}"
    if log.firmware:
        kind = _from_text(log.firmware)
        if kind:
            return kind, f"firmware {log.firmware!r}"
    if "HEARTBEAT" in log:
        hb = log["HEARTBEAT"]
        if "type" in hb and len(hb):
            mav = int(hb["type"].mode().iloc[0])
            kind = _MAV_TYPE.get(mav)
            if kind:
                return kind, f"HEARTBEAT MAV_TYPE {mav}"
    params = log.params or {}
    if "Q_ENABLE" in params or any(k.startswith("TECS_") for k in params):
        return "plane", "parameters (Q_ENABLE / TECS_*)"
    if "FRAME_CLASS" in params or "ATC_RAT_RLL_P" in params:
        return "copter", "parameters (FRAME_CLASS / ATC_RAT_RLL_P)"
    if "CRUISE_SPEED" in params:
        return "rover", "parameters (CRUISE_SPEED)"
    return "unknown", "no firmware string, VER, HEARTBEAT or telling parameter"


def require_multicopter(log) -> str:
    """Refuse a log of a known non-copter vehicle (:class:`IdentificationError`); return the type.

    An ``unknown`` type is let through: logs written by tools other than
    ArduPilot often carry no firmware string.
    """
    kind, evidence = vehicle_type(log)
    if kind not in ("copter", "unknown"):
        raise IdentificationError(
            f"{log.path}: a {kind} log ({evidence}): identification and replay model a multicopter's "
            "altitude loop (altitude command -> collective thrust -> altitude); inspect it instead"
        )
    return kind
