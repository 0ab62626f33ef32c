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

Which airframe (not which kind) flew a log: :func:`identify_vehicle`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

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


# ---------------------------------------------------------------------------- which airframe
#: The flight controller's unique id as ArduPilot prints it at boot (``MSG``): the board's
#: name and its 96-bit MCU id in three hex words, e.g. ``CubeOrange 002E0046 3030510A 33303739``.
_UID = re.compile(r"^\s*(\S+)\s+([0-9A-Fa-f]{8})\s+([0-9A-Fa-f]{8})\s+([0-9A-Fa-f]{8})\s*$")
VEHICLE_RULES = ("override", "brd_serial_num", "fc_uid", "sysid_thismav", "folder")


@dataclass(frozen=True)
class VehicleIdentity:
    """Which airframe flew a log: its id, the rule that gave it and the evidence read.

    ``rule`` is one of :data:`VEHICLE_RULES`; ``evidence`` the value it was read
    from (``BRD_SERIAL_NUM = 1001``, ``MSG 'CubeOrange 002E0046 3030510A 33303739'``...).
    """

    vehicle: str
    rule: str
    evidence: str


def _number(x) -> float | None:
    try:
        f = float(x)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def board_uid(messages) -> tuple[str, str] | None:
    """``(uid, the MSG text)`` of the first boot message that names the board and its unique id."""
    for text in messages:
        m = _UID.match(str(text))
        if m:
            return "".join(m.group(2, 3, 4)).lower(), " ".join(str(text).split())
    return None


def log_messages(log) -> list[str]:
    """The log's ``MSG`` texts, in order (none when it logs no ``MSG``)."""
    if "MSG" not in log or "Message" not in log["MSG"]:
        return []
    return [str(x) for x in log["MSG"]["Message"].tolist()]


def identify_vehicle(params: dict, messages, path, override: str | None = None) -> VehicleIdentity:
    """The vehicle id, first found wins (documented in ``docs/fleet.md``).

    1. ``override`` (``fleet ingest --vehicle``);
    2. ``BRD_SERIAL_NUM`` when not 0: ``sn<number>``;
    3. the flight controller's unique id from the boot ``MSG`` records
       (:func:`board_uid`; ArduPilot logs no serial in ``VER``, whose ``APJ``
       board id names the board's kind, not one board): ``fc-<24 hex digits>``;
    4. ``SYSID_THISMAV`` when not its default 1: ``sysid<number>``;
    5. the name of the folder holding the log.

    A board moved to another airframe keeps its id (rule 3): set
    ``BRD_SERIAL_NUM`` per airframe where that matters.
    """
    if override:
        return VehicleIdentity(str(override), "override", f"--vehicle {override}")
    params = params or {}
    sn = _number(params.get("BRD_SERIAL_NUM"))
    if sn is not None and sn != 0:
        return VehicleIdentity(f"sn{int(sn)}", "brd_serial_num", f"BRD_SERIAL_NUM = {int(sn)}")
    uid = board_uid(messages or ())
    if uid is not None:
        return VehicleIdentity(f"fc-{uid[0]}", "fc_uid", f"MSG {uid[1]!r}")
    sysid = _number(params.get("SYSID_THISMAV"))
    if sysid is not None and sysid != 1:
        return VehicleIdentity(f"sysid{int(sysid)}", "sysid_thismav", f"SYSID_THISMAV = {int(sysid)}")
    folder = Path(path).resolve().parent.name or "unknown"
    return VehicleIdentity(folder, "folder", f"folder {folder!r} (no BRD_SERIAL_NUM, board id or SYSID_THISMAV)")
