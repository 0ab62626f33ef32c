"""Following the remedies ``logtool identify --json`` and ``evaluate`` give (issue 18, item 8), for the tests
on the shared real logs (tests/test_identify_shared.py) and the odd logs (tests/test_identify_odd.py): each
remedy with ``args`` is followed by identifying again with them, until the chain ends in a model ``evaluate``
replays or in a refusal with no further remedy, in a few steps and without a cycle."""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

from typer.testing import CliRunner

from logtool.cli import app
from logtool.formats.model import read_model_file

#: a physical cause: a number with its unit (m, m/s, s, Hz, throttle), or a channel the firmware did not log
PHYSICAL = re.compile(r"\d[\d.e+-]* ?(m/s|m|s|Hz|\(throttle)|the log has none of|validation flight logs")
MAX_STEPS = 4


def identify_json(log: Path, args: tuple, out_dir: Path) -> tuple[int, dict, Path]:
    """``identify LOG --json --out ... *args``: the exit code, the JSON printed and the model file's path."""
    out = out_dir / f"{Path(log).stem}-{abs(hash(args)):x}.model.json"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = CliRunner().invoke(app, ["identify", str(log), "--json", "--out", str(out), *args])
    assert r.exit_code in (0, 1), (log, args, r.exit_code, r.output)
    assert "Traceback" not in r.output
    return r.exit_code, json.loads(r.stdout), out


def evaluate_takes(model: Path) -> tuple[bool, dict | None]:
    """Whether ``evaluate`` replays ``model`` (its own check, :func:`logtool.workflows.evaluate.plan_tasks`), and
    its refusal (:func:`~logtool.workflows.evaluate.replay_refusal`) when not."""
    from logtool.workflows.evaluate import make_settings, plan_tasks, replay_refusal

    skips: list = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tasks, _ = plan_tasks([str(model)], make_settings("pid"), skips)
    refusal = replay_refusal(read_model_file(model))
    assert bool(tasks) == (refusal is None) == (not skips), (model, skips, refusal)
    return bool(tasks), refusal


def next_steps(code: int, doc: dict, out: Path) -> tuple[list, str]:
    """The remedies with ``args`` of one identify's output, and how the chain ends when there are none."""
    follow = [lp["remedy"]["args"] for lp in doc["loops"] if lp.get("remedy") and lp["remedy"]["args"]]
    for lp in doc["loops"]:
        rem = lp.get("remedy")
        assert rem is None or (set(rem) == {"args", "why"} and rem["why"]), rem
        # a remedy the text names is in the machine form too
        assert rem is not None or not any("remedy:" in r for r in lp["verdict_reasons"]), lp["verdict_reasons"]
    if code == 1:
        rem = doc["remedy"]
        if rem and rem["args"]:
            return follow + [rem["args"]], ""
        return follow, f"identify refuses: {doc['error']}"
    takes, refusal = evaluate_takes(out)
    if takes:
        return follow, "evaluate replays the model"
    assert PHYSICAL.search(refusal["reason"]) or "rejected" in refusal["reason"], refusal
    assert refusal["remedy"] is not None or "remedy:" not in refusal["reason"], refusal
    if refusal["remedy"] and refusal["remedy"]["args"]:
        return follow + [refusal["remedy"]["args"]], ""
    return follow, f"evaluate refuses: {refusal['reason']}"


def follow_remedies(log: Path, first: tuple, out_dir: Path) -> list[list]:
    """Every chain from ``first`` (identify's output with the defaults): each a list of ``(args, end)``
    steps, following each remedy's ``args`` (added to the previous ones, a flag given again replaced)."""
    chains, todo = [], [[((), first)]]
    while todo:
        path = todo.pop()
        args, (code, doc, out) = path[-1]
        steps, end = next_steps(code, doc, out)
        if end:
            chains.append([a for a, _ in path] + [end])
        for extra in steps:
            new = merged(args, extra)
            assert new not in [a for a, _ in path], f"{log}: remedy {extra} leads back to {new} (a cycle)"
            assert len(path) < MAX_STEPS, f"{log}: no end after {MAX_STEPS} remedies: {[a for a, _ in path]}"
            todo.append(path + [(new, identify_json(log, new, out_dir))])
    return chains


def merged(args: tuple, extra: list) -> tuple:
    """``args`` with the options of ``extra`` (pairs of flag and value) set, a flag given again replaced."""
    opts = dict(zip(args[::2], args[1::2]))
    opts.update(zip(extra[::2], extra[1::2]))
    return tuple(x for kv in opts.items() for x in kv)
