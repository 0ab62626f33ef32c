"""``logtool export``: a model file's ARX model for python-control, scipy, MATLAB or as JSON.

:func:`export_model` reads a ``logtool.model`` file, takes one of its ARX
sections (default: the preferred one) and writes it in the form ``to`` names:

- ``control``, ``scipy``: a Python module that builds the object
  (``control.tf`` / ``scipy.signal.dlti``) from the exact coefficients
  (:meth:`logtool.sysid.arx.ArxModel.transfer_function`: the delay as
  ``z^-nk``, nothing dropped) and names the offsets and operating point;
- ``mat``: MATLAB's ``idpoly`` fields (``A``, ``B`` with ``nk`` leading zeros,
  ``C``, ``D``, ``F``, ``Ts``, ``InputName``, ``OutputName``,
  ``NoiseVariance`` when the file knows it) with :func:`scipy.io.savemat`, so that
  ``m = load('x.mat'); sys = idpoly(m.A, m.B, 1, 1, 1, m.NoiseVariance, m.Ts)``;
- ``json``: schema ``logtool.export`` version 1, the fields of :meth:`Exported.to_dict`
  (``num``/``den`` in descending powers of ``z``, ``ts_s``, ``delay_samples``, the
  ``arx`` coefficients, ``offset``, ``static_offset``, ``operating_point``, the
  signal names and ``noise_variance``; a non-finite number is ``null``).

The transfer function has no constant term: the model is
``y = G(q) u + static_offset``, with ``static_offset = offset / A(1)``, and
around the operating point ``(u0, y0)`` (``u0`` the mean command of the
validation data when the file has it, else 0; ``y0`` the model's equilibrium
there) ``y - y0 = G(q) (u - u0)``.  Every output states both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from .._jsonio import atomic_path, check_writable, to_jsonable, write_json
from ..errors import ConfigError, OutputError
from ..formats.model import ARX_SECTIONS, read_model_file
from ..sysid.arx import ArxModel

TARGETS = ("control", "scipy", "mat", "json")
#: the file ending each target is written with (``--out`` must end so)
SUFFIXES = {"control": ".py", "scipy": ".py", "mat": ".mat", "json": ".json"}
SECTIONS = ("preferred", *ARX_SECTIONS)
SCHEMA, VERSION = "logtool.export", 1


@dataclass(frozen=True)
class Exported:
    """What :func:`export_model` wrote: the model, its names and operating point, the file."""

    model: ArxModel
    section: str
    input_name: str
    output_name: str
    u0: float
    y0: float
    operating_point_source: str
    noise_variance: float | None
    out: Path
    to: str

    def to_dict(self) -> dict:
        num, den = self.model.transfer_function()
        return {
            "source_section": self.section, "to": self.to, "out": str(self.out),
            "arx": self.model.to_dict(), "num": [float(x) for x in num], "den": [float(x) for x in den],
            "variable": "z (descending powers)", "ts_s": self.model.ts_s, "delay_samples": self.model.nk,
            "offset": self.model.offset, "static_offset": self.model.static_offset,
            "operating_point": {"u0": self.u0, "y0": self.y0, "source": self.operating_point_source},
            "input_name": self.input_name, "output_name": self.output_name,
            "noise_variance": self.noise_variance,
            "convention": "A(q) y(t) = B(q) u(t - nk) + offset; y = G(q) u + static_offset; "
                          "y - y0 = G(q) (u - u0)",
        }


def export_model(path: str | Path, to: str, out: str | Path, section: str = "preferred") -> Exported:
    """Read the model file ``path`` and write its ``section`` to ``out`` in the form ``to``."""
    if to not in TARGETS:
        raise ConfigError(f"--to {to!r}: expected one of {', '.join(TARGETS)}")
    out = Path(out)
    if out.suffix.lower() != SUFFIXES[to]:
        raise ConfigError(f"--out {out}: expected a file name ending in {SUFFIXES[to]} for --to {to}")
    if out.is_dir():
        raise OutputError(f"cannot write {out}: it is a directory")
    check_writable(out)
    exported = _read(Path(path), to, out, section)
    {"control": _write_python, "scipy": _write_python, "mat": _write_mat, "json": _write_json}[to](exported)
    return exported


def _read(path: Path, to: str, out: Path, section: str) -> Exported:
    """The section's model, its signal names and its operating point."""
    mf = read_model_file(path)
    if section not in SECTIONS:
        raise ConfigError(f"--section {section!r}: expected one of {', '.join(SECTIONS)}")
    name = mf.preferred if section == "preferred" else section
    d = mf.arx_dict(name)
    if d is None:
        raise ConfigError(f"{path}: has no {name!r} model (expected one of the file's ARX sections)")
    model = ArxModel.from_dict(d)
    src = mf.get("source") or {}
    u0, where = 0.0, "zero input (the file has no validation data)"
    data = mf.get("validation_data") or {}
    us = [x for x in (data.get("u") or []) if isinstance(x, (int, float)) and math.isfinite(x)]
    if us:
        u0, where = math.fsum(us) / len(us), "mean command of the file's validation data"
    y0 = model.equilibrium(u0)
    rms = mf.section(name).info.get("residual_rms")
    noise = float(rms) ** 2 if isinstance(rms, (int, float)) and math.isfinite(rms) else None
    return Exported(model, name, str(src.get("input") or "u"), str(src.get("output") or "y"),
                    u0, y0 if math.isfinite(y0) else math.nan, where, noise, out, to)


def _write_python(e: Exported) -> None:
    num, den = e.model.transfer_function()
    d = to_jsonable(e.to_dict())  # no equilibrium (a pole at z = 1): None, which Python can read back
    if e.to == "control":
        build = (f"import control\n\nsys = control.tf({num.tolist()!r}, {den.tolist()!r}, {e.model.ts_s!r}, "
                 f"inputs={e.input_name.replace('.', '_')!r}, outputs={e.output_name.replace('.', '_')!r})\n"
                 "# python-control refuses '.' in a signal name: INPUT_NAME and OUTPUT_NAME are the log's\n")
    else:
        build = f"from scipy import signal\n\nsys = signal.dlti({num.tolist()!r}, {den.tolist()!r}, dt={e.model.ts_s!r})\n"
    text = (f'"""{e.section} model of logtool export (logtool.model ARX, exact coefficients).\n\n'
            f"{d['convention']}\nThe delay is in G: {e.model.nk} sample(s), the denominator's extra degree.\n"
            f'"""\n\n{build}\n'
            f"TS_S = {e.model.ts_s!r}\nDELAY_SAMPLES = {e.model.nk!r}\n"
            f"OFFSET = {d['offset']!r}  # constant term of the difference equation\n"
            f"STATIC_OFFSET = {d['static_offset']!r}  # y at rest for u = 0 (None: no equilibrium)\n"
            f"OPERATING_POINT = {d['operating_point']!r}\n"
            f"INPUT_NAME, OUTPUT_NAME = {e.input_name!r}, {e.output_name!r}\n"
            f"for _k, _v in (('offset', OFFSET), ('static_offset', STATIC_OFFSET), "
            f"('operating_point', OPERATING_POINT), ('input_name', INPUT_NAME), ('output_name', OUTPUT_NAME)):\n"
            "    setattr(sys, _k, _v)\n")
    _write_text(e.out, text)


def _write_mat(e: Exported) -> None:
    import numpy as np
    from scipy.io import savemat

    m = e.model
    fields = {
        "A": m.a_poly.reshape(1, -1), "B": m.b_poly.reshape(1, -1),  # B with nk leading zeros (idpoly's)
        "C": np.ones((1, 1)), "D": np.ones((1, 1)), "F": np.ones((1, 1)),
        "Ts": float(m.ts_s), "InputName": np.array([e.input_name], dtype=object),
        "OutputName": np.array([e.output_name], dtype=object), "TimeUnit": "seconds",
        "Offset": m.offset, "StaticOffset": m.static_offset,
        "OperatingPoint": {"u0": e.u0, "y0": e.y0, "source": e.operating_point_source},
        "Notes": e.to_dict()["convention"],
    }
    if e.noise_variance is not None:
        fields["NoiseVariance"] = e.noise_variance
    with atomic_path(e.out, suffix=".mat") as tmp:
        try:
            savemat(tmp, fields, oned_as="row")
        except OSError as exc:
            raise OutputError(f"cannot write {e.out}: {exc.strerror or exc}") from None


def _write_json(e: Exported) -> None:
    write_json(e.out, e.to_dict(), SCHEMA, VERSION)


def _write_text(path: Path, text: str) -> None:
    with atomic_path(path) as tmp:
        try:
            tmp.write_text(text, encoding="utf-8")
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
