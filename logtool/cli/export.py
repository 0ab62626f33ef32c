"""``logtool export MODEL --to control|scipy|mat|json --out FILE``: a model for the field's tools."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from .app import command_app
from .choices import Choices

app = command_app()

#: :data:`logtool.workflows.export.TARGETS` and ``SECTIONS`` (tests/test_cli_lazy.py checks the copies)
TARGETS = ("control", "scipy", "mat", "json")
SECTIONS = ("preferred", "arx", "refined", "before_release", "after_release")


@app.command("export")
def export_cmd(
    model: Path = typer.Argument(..., readable=False, help="A model file (logtool identify)."),
    to: str = typer.Option(..., "--to", parser=Choices(TARGETS),
                           help="control: a Python file building a python-control TransferFunction; scipy: one "
                                "building a scipy.signal.dlti; mat: MATLAB idpoly fields (scipy.io.savemat); "
                                "json: the coefficients, offsets and operating point."),
    out: Path = typer.Option(..., "--out", "-o", help="The file written (.py for control and scipy, .mat, .json)."),
    section: str = typer.Option("preferred", "--section", parser=Choices(SECTIONS),
                                help="Which of the file's ARX models (default: the one it prefers)."),
    as_json: bool = typer.Option(False, "--json", help="Print what was exported as JSON on stdout (keys num, "
                                                       "den, ts_s, delay_samples, offset, operating_point, out)."),
) -> None:
    """Export a model file's ARX model to python-control, scipy, MATLAB or JSON, the delay kept exactly.

    The transfer function G(z) holds the delay (nk samples, no sample dropped) but
    not the offset: y = G(q) u + static_offset, and y - y0 = G(q) (u - u0) around
    the operating point, both printed and written into the file.

    Example:

    \b
        logtool export flight.model.json --to mat --out flight.mat
        logtool export flight.model.json --to control --out flight_tf.py
    """
    from .._jsonio import to_jsonable
    from ..workflows.export import export_model

    e = export_model(model, to, out, section)
    d = e.to_dict()
    if as_json:
        typer.echo(json.dumps(to_jsonable(d), indent=2, allow_nan=False))
        return
    op = d["operating_point"]
    typer.echo(f"{e.section} model of {model}: {e.input_name} -> {e.output_name}, ts = {e.model.ts_s:g} s, "
               f"delay {e.model.nk} sample(s)")
    typer.echo(f"G(z) = ({' '.join(f'{x:+.6g}' for x in d['num'])}) / ({' '.join(f'{x:+.6g}' for x in d['den'])}) "
               "(descending powers of z)")
    typer.echo(f"offset {e.model.offset:.6g} (difference equation), static offset {e.model.static_offset:.6g}: "
               f"y = G(q) u + static offset")
    typer.echo(f"operating point u0 = {op['u0']:.6g}, y0 = {op['y0']:.6g} ({op['source']}): "
               "y - y0 = G(q) (u - u0)")
    typer.echo(f"wrote {e.out} (--to {to})")
