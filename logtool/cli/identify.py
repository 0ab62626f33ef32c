"""``logtool identify LOG...``: ARX221 + FOPTD + RLS from flight logs, written as a model file."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import List, Optional

import typer

from ..errors import ConfigError, IdentificationError, LogtoolError, about
from .app import command_app
from .choices import FOPTD_METHODS, OFFSET_MODES, Choices


def _pct(x) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.1f}%"


def segment_table(rows: list, con) -> None:
    """The candidate stretches (:func:`logtool.sysid.data.candidate_segments`) and what became of each."""
    from ..workflows.flags import flagged

    if not rows:
        return
    con.print("candidate segments (airborne stretches by mode, less the take-off, landing and mode-change margins):")
    style = {"used": "bold green", "usable": "green", "rejected": "red"}
    logs = {r.get("log") for r in rows}
    for r in rows:
        left = (f"{r['t_start_s']:.1f}-{r['t_end_s']:.1f} s ({r['duration_s']:.1f} s)" if r["duration_s"] > 0
                else "nothing")
        who = f"{r['log']}: " if len(logs) > 1 else ""
        con.print(f"  [{style.get(r['status'], '')}]{r['status']:<8}[/] {who}{r['modes']} "
                  f"{r['stretch_start_s']:.1f}-{r['stretch_end_s']:.1f} s ({r['kind']}) -> {left}: {flagged(r['reason'])}"
                  + (f"; offers {r['offers']}" if r["status"] == "used" and r.get("offers") else ""))


def _summary(model, out_path: Path) -> None:
    from rich.console import Console

    d = model.doc
    con = Console(highlight=False, soft_wrap=True)
    _summary_models(d, con)
    _summary_fits(d, con)
    _summary_dynamics(d, con)
    _summary_releases(d, con)
    loop_table(d.get("loops") or [], con, d.get("preferred_loop"))
    con.print(f"model file: {out_path}")


def _ci(v, ci, fmt: str = ".3g") -> str:
    if v is None:
        return "n/a"
    return f"{v:{fmt}}" + (f" [{ci[0]:{fmt}}, {ci[1]:{fmt}}]" if ci else "")


def loop_table(loops: list, con, preferred: str | None) -> None:
    """The vertical loops (:mod:`logtool.sysid.loops`): each loop's verdict, its numbers with 95 % intervals,
    and the reasons, one block per loop."""
    if not loops:
        return
    con.print("[bold]loops[/bold] (95 % intervals; fits on validation; baselines: static gain, pure delay):")
    for lp in loops:
        band = lp.get("coherent_band_hz")
        ts = "n/a" if lp["ts_s"] is None else f"{lp['ts_s']:g} s"
        con.print(f"  {lp['loop']}: {lp['input']} -> {lp['output']}, ts {ts}: [bold]{lp['verdict'].upper()}[/bold]")
        if lp.get("dc_gain") is not None:
            con.print(f"    DC gain {_ci(lp['dc_gain'], lp.get('dc_gain_ci95'))}, t63 "
                      f"{_ci(lp.get('t63_s'), lp.get('t63_ci95_s'))} s, delay {_ci(lp.get('delay_s'), lp.get('delay_ci95_s'))} s, "
                      f"ARX{lp['na']}{lp['nb']}{lp['nk']}")
            con.print(f"    fit {_pct(lp.get('fit_validation_pct'))} vs static {_pct(lp.get('fit_static_baseline_pct'))}, "
                      f"pure delay {_pct(lp.get('fit_delay_baseline_pct'))}; coherent band "
                      + ("none" if band is None else f"{band[0]:.3g}-{band[1]:.3g} Hz"))
        for r in lp["verdict_reasons"]:
            con.print(f"    {r}")
        rem = lp.get("remedy")
        if rem:
            con.print(f"    remedy: {rem['why']}" + (f" (identify {' '.join(rem['args'])})" if rem["args"] else ""))
    con.print(f"preferred loop: {preferred or 'none (no loop has a model)'}")


def consistency_table(rows: list, con) -> None:
    """Per loop over the flights of ``--each``: median and spread (max - min) of DC gain, t63, delay."""
    from rich.table import Table

    t = Table(title="consistency across flights (median, spread = max - min, of the loops with a model)")
    for c in ("loop", "flights", "DC gain", "t63 s", "delay s", "verdicts"):
        t.add_column(c)

    def cell(r, key):
        m, sp = r[f"{key}_median"], r[f"{key}_spread"]
        return "n/a" if m is None else f"{m:.3g} (spread {sp:.3g})"

    for r in rows:
        t.add_row(r["loop"], str(r["n_flights"]), cell(r, "dc_gain"), cell(r, "t63_s"), cell(r, "delay_s"),
                  ", ".join(r["verdicts"]))
    con.print(t)


def _summary_models(d: dict, con) -> None:
    """Signals, segments and the ARX and refined coefficients."""
    from ..workflows.flags import flagged

    src = d["source"]
    con.print(f"[bold]logtool identify[/bold]: {src['input']} -> {src['output']}, ts = {d['ts_s']:g} s, "
              f"{src['n_samples']} samples in {len(src['segments'])} segment(s)")
    segment_table(d.get("segments") or [], con)
    con.print(f"segment: {flagged(src['segment_choice'])}")
    for n in src.get("notes") or []:
        con.print(f"note: {n}")
    arx = d["arx"]
    opts = src["options"]
    con.print(
        f"ARX{opts['na']}{opts['nb']}{opts['nk']}: a = [{', '.join(f'{x:.4f}' for x in arx['a'])}], "
        f"b = [{', '.join(f'{x:.4f}' for x in arx['b'])}], offset = {arx['offset']:.4f}, "
        f"DC gain {arx['dc_gain']:.3f}, poles |p| = {', '.join(f'{p:.4f}' for p in arx['pole_moduli'])}, "
        f"{'stable' if arx['stable'] else 'UNSTABLE'}"
    )
    ref = d.get("refined")
    if ref:
        con.print(
            f"refined (output error): a = [{', '.join(f'{x:.4f}' for x in ref['a'])}], "
            f"b = [{', '.join(f'{x:.4f}' for x in ref['b'])}], DC gain {ref['dc_gain']:.3f}, "
            f"{'stable' if ref['stable'] else 'UNSTABLE'}, {'improved' if ref['improved'] else 'not improved: ARX kept'}"
        )


def _summary_fits(d: dict, con) -> None:
    """The fit table, the baselines, the verdict, the untrimmed interval and the offset study."""
    from rich.table import Table

    f = d["fit_percent"]
    t = Table(title="fit percent (100 (1 - |y - yhat| / |y - mean y|), MATLAB compare)")
    for c in ("model", "estimation", "validation"):
        t.add_column(c)
    t.add_row("ARX, free-run simulation", _pct(f.get("estimation")), _pct(f.get("validation")))
    t.add_row("ARX, one-step prediction", _pct(f.get("estimation_one_step")), _pct(f.get("validation_one_step")))
    if "refined_validation" in f:
        t.add_row("refined, free-run simulation", _pct(f.get("refined_estimation")), _pct(f.get("refined_validation")))
    t.add_row("static baseline y = g u + c", _pct(f.get("estimation_static_baseline")),
              _pct(f.get("validation_static_baseline")))
    t.add_row("y = u", "", _pct(f.get("validation_identity_baseline")))
    con.print(t)
    con.print(f"baseline: {d['baseline_verdict']}")
    from ..formats.model import VERDICTS

    colour = dict(zip(VERDICTS, ("green", "yellow", "red"))).get(d["verdict"], "")
    con.print(f"[bold {colour}]verdict: {d['verdict'].upper()}[/]")
    for r in d.get("verdict_reasons") or []:
        con.print(f"  {r}")
    w = d.get("whole_interval")
    if w and "validation" in w:
        con.print(
            f"untrimmed holding interval ({', '.join(f'{a:.1f}-{b:.1f}' for a, b in w['segments'])} s): ARX validation "
            f"{_pct(w['validation'])} vs static {_pct(w['validation_static_baseline'])}, y = u "
            f"{_pct(w['validation_identity_baseline'])}"
        )
    os_ = d.get("offset_study") or {}
    if os_:
        con.print("offsets (validation fit, DC gain): " + "; ".join(
            f"{k}: {_pct(v.get('validation'))}, {v['dc_gain']:.3f}" if "validation" in v else f"{k}: refused"
            for k, v in os_.items()))


def _summary_dynamics(d: dict, con) -> None:
    """Residual tests, FOPTD, DMC tuning and RLS across the releases."""
    r = d["residuals"]
    con.print(f"residuals: {r['autocorrelation']['verdict']}")
    con.print(f"           {r['cross_correlation']['verdict']}")
    con.print(f"           {r['cross_correlation']['feedback_note']}")
    fo = d.get("foptd")
    if fo:
        con.print(f"FOPTD ({fo['method']}): K = {fo['K']:.4f}, tau = {fo['tau_s']:.4f} s, delay = {fo['delay_s']:.4f} s")
    dm = d.get("dmc_tuning")
    if dm:
        con.print(f"DMC tuning (eq. 3.103-3.106): p = {dm['p']}, c = {dm['c']}, k = {dm['k']}, T = {d['ts_s']:g} s")
    rl = d.get("rls")
    if rl:
        fin = rl["final"]
        con.print(f"RLS (lambda {rl['lam']:g}, rho {rl['rho']:g}) over {rl['segment'][0]:.1f}-{rl['segment'][1]:.1f} s: "
                  "final " + ", ".join(f"{k} = {v:.4f}" for k, v in fin.items()))
        for rel in rl.get("releases") or []:
            if rel.get("delta_a1") is None:
                con.print(f"  release at {rel['t_s']:.1f} s: {rel.get('note', '')}")
            else:
                st = rel.get("settling_time_s")
                con.print(f"  release at {rel['t_s']:.1f} s: a1 {rel['a1_before']:.4f} -> {rel['a1_after']:.4f} "
                          f"(delta {rel['delta_a1']:+.4f}), settled within "
                          + (f"{st:.1f} s" if st is not None else "n/a (did not settle)"))


def _summary_releases(d: dict, con) -> None:
    """The before/after-release models and the release disturbance response."""
    for key in ("before_release", "after_release"):
        m = d.get(key)
        if m:
            val = m.get("validation_fit_percent")
            con.print(f"{key.replace('_', ' ')} ({m['segment'][0]:.1f}-{m['segment'][1]:.1f} s): "
                      f"a = [{', '.join(f'{x:.4f}' for x in m['a'])}], b = [{', '.join(f'{x:.4f}' for x in m['b'])}], "
                      f"DC gain {m['dc_gain']:.3f}, validation fit {_pct(val)}"
                      + (f" ({'validates' if m.get('validates') else 'does NOT validate'}: "
                         f"{m.get('validates_reason', '')})" if "validates" in m else ""))
    rd = d.get("release_disturbance")
    if rd:
        con.print(f"release disturbance at {rd['t_release_s']:.2f} s (free-run residual of {rd['plant_model']}): "
                  f"peak {rd['peak_m']:+.3f} m at {rd['peak_t_s']:.2f} s, {rd['final_m']:+.3f} m after "
                  f"{rd['t_s'][-1]:.1f} s, step-driven model fit {_pct(rd['fit_percent'])}")


app = command_app()


@app.command("identify")
def identify_cmd(
    logs: List[Path] = typer.Argument(..., readable=False, help="DataFlash logs; several are merged as separate experiments "
                                                "(or identified one by one with --each)."),
    input: str = typer.Option("CTUN.DAlt", "--input", help="Input channel (MESSAGE.Field or channel name)."),
    output: Optional[str] = typer.Option(None, "--output", help="Output channel (default: the altitude channel)."),
    ts: Optional[float] = typer.Option(None, "--ts", help="Sample time in s (default: from the data)."),
    t_from: Optional[float] = typer.Option(None, "--from", help="Segment start, s since boot."),
    t_to: Optional[float] = typer.Option(None, "--to", help="Segment end, s since boot."),
    validate: Optional[Path] = typer.Option(
        None, "--validate", "--validate-on", readable=False,
        help="Validate on this log (another flight of the same vehicle) instead of the last third (its automatic "
             "segment; its whole span with --from/--to); every loop is validated on it.",
    ),
    merge: bool = typer.Option(False, "--merge", help="Merge logs of different vehicles into one model."),
    na: int = typer.Option(2, "--na", help="Order of A."),
    nb: int = typer.Option(2, "--nb", help="Order of B."),
    nk: int = typer.Option(1, "--nk", help="Input delay in samples."),
    offset: str = typer.Option("segment", "--offset", parser=Choices(OFFSET_MODES), help="Offset handling."),
    trim: bool = typer.Option(True, "--trim/--no-trim", help="Cut quiet command stretches from the automatic segment."),
    refine: bool = typer.Option(True, "--refine/--no-refine", help="Output-error refinement of the ARX estimate."),
    foptd: str = typer.Option("two-point", "--foptd", parser=Choices(FOPTD_METHODS), help="FOPTD method."),
    foptd_max_nfev: Optional[int] = typer.Option(None, "--foptd-max-nfev", help="Evaluation limit of the FOPTD fit."),
    lam: float = typer.Option(0.98, "--lambda", help="RLS forgetting factor."),
    load_channel: Optional[str] = typer.Option(None, "--load-channel", help="Load PWM source, e.g. RCIN.C7."),
    out: Optional[Path] = typer.Option(
        None, "--out", "-o",
        help="Model file (default: <first log stem>.model.json beside it); with --each, the folder of the model files."),
    each: bool = typer.Option(False, "--each", help="Identify every log separately: <stem>.model.json in --out."),
    jobs: int = typer.Option(1, "--jobs", help="Parallel processes for --each."),
    json_out: bool = typer.Option(False, "--json", help="Print the model JSON on stdout (when no model can be made: error, remedy, loops)."),
    boot: Optional[int] = typer.Option(
        None, "--boot", help="Which boot of a log that holds several (time since boot restarts), from 1."),
    flight: Optional[int] = typer.Option(
        None, "--flight", help="Which flight of the log (take-off to landing, from 1, as inspect lists them)."),
) -> None:
    """Identify the command-to-altitude model (ARX, refined, FOPTD, DMC tuning, RLS) from flight logs.

    Example:

    \b
        logtool identify flight.bin --out flight.model.json
    """
    from .._jsonio import check_writable, output_dir
    from ..workflows.identify import identify_file

    options = dict(input=input, output=output, ts_s=ts, t_from=t_from, t_to=t_to, validate=validate, na=na, nb=nb,
                   nk=nk, offset=offset, trim=trim, refine=refine, foptd=foptd, foptd_max_nfev=foptd_max_nfev,
                   lam=lam, load_channel=load_channel, boot=boot, flight=flight, merge=merge)
    if each:
        _each(logs, out, jobs, options, json_out)
        return
    if jobs != 1:
        raise ConfigError(f"--jobs {jobs}: only with --each (one model from merged logs is one job)")
    out_path = out if out is not None else logs[0].with_name(logs[0].stem + ".model.json")
    if out_path.is_dir():
        raise ConfigError(f"--out {out_path}: is a directory, expected a file name (or give --each)")
    # a missing folder is created, as by every command's --out; then probed (before the work)
    folder = out_path.parent if str(out_path.parent) else Path(".")
    check_writable(folder, f"--out {out_path}: folder", folder=True)
    output_dir(folder, f"--out {out_path}: folder")
    check_writable(out_path)
    try:
        model = identify_file(logs, out_path, **options)
    except LogtoolError as exc:
        failed_report(exc, json_out)
        raise
    if json_out:
        sys.stdout.write(out_path.read_text(encoding="utf-8"))
    else:
        _summary(model, out_path)


def failed_report(exc, json_out: bool) -> None:
    """What an identification that failed still says: on ``--json``, one JSON object (``error``, its
    ``remedy``, ``model_file`` null, the ``loops`` and ``preferred_loop`` it could identify); else the
    candidate segments and the loop table.  The error line follows (exit 1): no model file is written."""
    loops = getattr(exc, "loops", None) or {}
    if json_out:
        import json

        from .._jsonio import to_jsonable
        from ..workflows.flags import flagged

        doc = {"error": flagged(str(exc)), "remedy": getattr(exc, "remedy", None), "model_file": None,
               "loops": loops.get("loops", []), "preferred_loop": loops.get("preferred_loop")}
        sys.stdout.write(json.dumps(to_jsonable(doc), indent=2, allow_nan=False) + "\n")
        return
    from rich.console import Console

    con = Console(highlight=False, soft_wrap=True)
    # the candidates say why no stretch could be used; the error line says what to do
    if isinstance(exc, IdentificationError) and hasattr(exc, "candidates"):
        if exc.candidates:
            segment_table(exc.candidates, con)
        else:
            con.print("candidate segments: none (no airborne stretch in the log)")
    if loops.get("loops"):
        con.print("no command-to-altitude model, so no model file; the loops identified all the same:")
        loop_table(loops["loops"], con, loops.get("preferred_loop"))


def _each(logs, out, jobs, options, json_out) -> None:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from .._jsonio import check_writable
    from ..workflows.identify import identify_each
    from .app import error_line, stderr_is_terminal, warning_line

    if out is None:
        raise ConfigError("--each needs --out FOLDER (one <stem>.model.json per log is written there)")
    if json_out:
        raise ConfigError("--json prints one model: not with --each")
    check_writable(out, folder=True)
    err = Console(stderr=True)
    with Progress(TextColumn("identify"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=err, transient=True, disable=not stderr_is_terminal()) as bar:
        task = bar.add_task("logs", total=len(logs))

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        results = identify_each(logs, out, jobs=jobs, progress=progress, **options)
    con = Console(highlight=False, soft_wrap=True)
    failed = 0
    for r in results:
        for w in dict.fromkeys(r.warnings):
            warning_line(about(Path(r.log).name, w))
        if r.ok:
            con.print(f"{r.log} -> {r.out} ({r.seconds:.1f} s)")
        else:
            failed += 1
            error_line(about(r.log, r.error))
    con.print(f"{len(results) - failed} of {len(results)} logs identified into {out}")
    from ..sysid.loops import consistency
    from ..workflows.identify import load_model

    # a log without a command-to-altitude model still gives its loops (EachResult.loops)
    flights = [{lp["loop"]: lp for lp in (load_model(r.out).doc.get("loops") if r.ok else r.loops["loops"]) or []}
               for r in results if r.ok or r.loops]
    if flights:
        consistency_table(consistency(flights), con)
    if failed:
        raise typer.Exit(1)
