"""Model files read for the replay, with what the files beside their source log add.

:func:`load_replay_models` reads a ``logtool.model`` file
(:func:`logtool.formats.model.read_model_file`, refusing another schema
or version, migrating version 1) and, when the model's source log is at hand (as written, or
beside the model file), the flown PID gains from its sidecar and the flown
vehicle's load sizing from its parameters and sidecar
(:mod:`logtool.io.sidecar`); :func:`logtool.replay.run.replay_models` makes
the replay's models of them.
"""

from __future__ import annotations

import math
from pathlib import Path

from ..errors import LogtoolError
from ..formats.model import read_model_file
from ..io.sidecar import sidecar_gains, sidecar_mass_kg
from ..replay.run import ReplayModels, replay_models
from ..replay.scenarios import LoadSizing


def load_replay_models(path: str | Path) -> ReplayModels:
    """Read a ``logtool.model`` file for the replay (refusing another schema or version)."""
    path = Path(path)
    model = read_model_file(path)
    log = model.source_log
    flown, flown_note = _flown_gains(log, path)
    return replay_models(model, path, flown, flown_note, sizing=_flown_sizing(log, path))


def _log_candidates(log: str | None, model_path: Path) -> list[Path]:
    if not log:
        return []
    out = [Path(log)]
    if not Path(log).is_absolute():
        out.append(model_path.parent / log)
    return out


def _flown_sizing(log: str | None, model_path: Path) -> LoadSizing | None:
    """The flown vehicle's ``K = PSC_POSZ_P x PSC_VELZ_P`` (its log's parameters) and mass (its sidecar).

    None when the source log is not at hand or has neither parameter.
    """
    from ..io import read_log

    for cand in _log_candidates(log, model_path):
        if not cand.is_file():
            continue
        try:
            prm = read_log(cand, types=["PARM"]).params
        except (LogtoolError, OSError):
            continue
        # ArduCopter 4.x names; 3.4-3.6: POS_Z_P, VEL_Z_P; 3.3 and older: THR_ALT_P, THR_RATE_P
        pz = next((prm[k] for k in ("PSC_POSZ_P", "POS_Z_P", "THR_ALT_P") if k in prm), None)
        vz = next((prm[k] for k in ("PSC_VELZ_P", "VEL_Z_P", "THR_RATE_P") if k in prm), None)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in (pz, vz)):
            continue
        mass, msrc = LoadSizing().mass_kg, "M 0.55 kg assumed (the log does not hold the mass)"
        found = sidecar_mass_kg(cand)
        if found is not None:
            mass, msrc = found[0], f"M {found[0]:g} kg from the sidecar {found[1]}"
        return LoadSizing(mass, float(pz) * float(vz),
                          f"the flown vehicle: K = position P {pz:.3g} x climb-rate P {vz:.3g} (PSC_POSZ_P x PSC_VELZ_P "
                          f"or their older names) from {cand.name}; {msrc}", mass_assumed=found is None,
                          stiffness_assumed=False)
    return None


def _flown_gains(log: str | None, model_path: Path) -> tuple[dict | None, str]:
    """The PID gains in the source log's sidecar (``<log>.truth.json``), resolved beside the model file too."""
    if not log:
        return None, "the model file names no source log"
    for cand in _log_candidates(log, model_path):
        gains = sidecar_gains(cand)
        if gains is not None:
            return gains, f"the flown gains ({gains.pop('controller')} flight, sidecar of {cand.name})"
    return None, f"no PID gains in a sidecar of {log}"
