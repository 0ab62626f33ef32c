"""The report's replay section (logtool.report.replay_section) and its figure: readable and honest about what
it assumes.

The assumption lines are the ones ``logtool evaluate`` writes (logtool.replay.scenarios.assumptions, called
here as evaluate calls it), so a change of their wording that the report no longer reads fails here.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from matplotlib.colors import to_hex

from logtool._jsonio import write_json
from logtool.control import registry
from logtool.replay.scenarios import SIM_MASS_KG, SIM_STIFFNESS_S2, LoadSizing, ReplayConfig, assumptions
from logtool.report import data as D
from logtool.report import figures as F
from logtool.report import replay_section as RS
from logtool.report.build import _Figures
from logtool.report.interactive import OKABE_ITO
from tests.test_report import make_results

MODEL = "m.json"  # the model file make_results' replays name


def _results(tmp_path, *, assumed: list[str], replay_cfg: dict | None = None, step_m: float = -0.12,
             noise_m: float = 0.02, direction: str = "drop") -> D.ReportInputs:
    """make_results' file with its replays' load step, noise and direction, evaluate's assumption lines
    (each after the model file's name, as evaluate writes them) and the replay settings."""
    path = make_results(tmp_path)
    doc = json.loads(path.read_text())
    for r in doc["records"]:
        if r["source"] == "replay":
            r.update(load_step_m=step_m, noise_m=noise_m, load_direction=direction)
    doc["assumptions"] = assumed
    doc["config"]["replay"] = replay_cfg or {}
    body = {k: v for k, v in doc.items() if k not in ("schema", "schema_version")}
    return D.load_inputs([write_json(path, body, "logtool.results", 1)])


def _figure_and_box(html: str) -> list[str]:
    """The figure rows that hold a replay figure: each one's assumption lines."""
    rows = re.findall(r'<div class="figrow"><figure data-pending="\d+"></figure>\n'
                      r'(<div class="note"><b>This figure assumes</b><ul>.*?</ul></div>)?</div>', html, re.S)
    return [re.findall(r"<li>(.*?)</li>", r) for r in rows]


def _section(inputs) -> str:
    return RS.replay_section(inputs, D.all_records(inputs), _Figures(dpi=30), max_replays=6)


def test_each_replay_figure_has_its_assumptions_beside_it(tmp_path):
    # evaluate's lines when neither mass, stiffness nor noise was given: the simulator's vehicle sized the load
    lines = assumptions(LoadSizing(), ReplayConfig(), load_kg=0.3, step_m=-0.12, noise_m=0.02)
    assert len(lines) == 3
    html = _section(_results(tmp_path, assumed=[f"{MODEL}: {x}" for x in lines]))
    (box,) = _figure_and_box(html)
    src = "the bundled simulator&#x27;s vehicle (M 0.55 kg, K = PSC_POSZ_P 0.4 x PSC_VELZ_P 4.0 = 1.6 s^-2)"
    assert box == ["load 0.3 kg drop as a command step of -0.120 m",
                   "assumed measurement noise 0.02 m (standard deviation; no validation residuals to estimate it "
                   "from)",
                   f"assumed vehicle mass M {SIM_MASS_KG:.4g} kg ({src})",
                   f"assumed inner-loop stiffness K {SIM_STIFFNESS_S2:.4g} s^-2 ({src})"]
    assert "This figure assumes" in html


def test_a_mass_given_in_the_settings_is_said_so_and_the_rest_still_assumed(tmp_path):
    cfg = ReplayConfig(vehicle_mass_kg=1.2, noise_m=0.05)
    lines = assumptions(LoadSizing().with_config(cfg), cfg, load_kg=0.3, step_m=-0.2, noise_m=None)
    assert len(lines) == 1 and lines[0].startswith("assumed inner-loop stiffness K")
    html = _section(_results(tmp_path, assumed=[f"{MODEL}: {x}" for x in lines], step_m=-0.2, noise_m=0.05,
                             replay_cfg={"vehicle_mass_kg": 1.2, "noise_m": 0.05}))
    (box,) = _figure_and_box(html)
    # the stiffness's source holds a "; " of its own: the line is kept whole, its parentheses closed
    assert box == ["load 0.3 kg drop as a command step of -0.200 m",
                   "measurement noise 0.05 m (standard deviation)",
                   "vehicle mass M 1.2 kg (given in the replay settings)",
                   "assumed inner-loop stiffness K 1.6 s^-2 (M 1.2 kg from the replay settings; otherwise the "
                   "bundled simulator&#x27;s vehicle (M 0.55 kg, K = PSC_POSZ_P 0.4 x PSC_VELZ_P 4.0 = 1.6 s^-2))"]


def test_another_model_files_assumptions_stay_beside_its_own_replays(tmp_path):
    lines = assumptions(LoadSizing(), ReplayConfig(), load_kg=0.3, step_m=-0.12, noise_m=0.02)
    html = _section(_results(tmp_path, assumed=[f"other.model.json: {x}" for x in lines]))
    (box,) = _figure_and_box(html)
    assert box == ["load 0.3 kg drop as a command step of -0.120 m", "measurement noise 0.02 m (standard deviation)"]
    # still listed once for the whole section, with the file they are about
    assert "other.model.json: assumed vehicle mass M" in html


# ---------------------------------------------------------------------- the figure
def test_the_controller_colours_are_okabe_ito_and_distinct():
    """Okabe & Ito (2008), "Color Universal Design": eight colours told apart with any colour vision."""
    colours = [registry.spec(n).colour.upper() for n in registry.names()]
    assert len(set(colours)) == len(colours)
    assert set(colours) <= set(OKABE_ITO)
    assert registry.spec("autopilot").colour == "#000000"


def _traces(names):
    t = np.arange(0, 20, 0.1)
    return [{"controller": c, "t_s": t, "reference_m": np.full(t.size, 5.0),
             "output_m": 5.0 + 0.4 * np.exp(-np.maximum(t - 5, 0) / (1 + i)) * (t >= 5),
             "command_m": 5.0 - 0.1 * i * (t >= 5)} for i, c in enumerate(names)]


@pytest.mark.parametrize("names", [["autopilot", "pid", "mrac", "dmc", "admc", "admc-smooth"], ["pid", "admc"]])
def test_replay_is_small_multiples_with_the_autopilot_dashed_in_each(names):
    fig = F.replay_responses(_traces(names), release_t_s=5.0)
    order = F.controller_order(names)
    alt = [ax for ax in fig.axes if ax.get_ylabel() == "Altitude (m)"]
    cmd = [ax for ax in fig.axes if ax.get_ylabel() == "Command (m)"]
    # one pair of panels per controller, in the report's order, the unused cells of the grid removed
    assert [ax.get_title() for ax in alt] == order and len(cmd) == len(names) and len(fig.axes) == 2 * len(names)
    for ax, name in zip(alt, order):
        own = [l for l in ax.lines if l.get_label() == name]
        assert len(own) == 1 and to_hex(own[0].get_color()) == registry.spec(name).colour.lower()
        assert own[0].get_linestyle() == ("--" if name == "autopilot" else "-")
        base = [l for l in ax.lines if l.get_label() == "autopilot"]
        # the autopilot, dashed, in every other controller's panel too (when it was replayed)
        assert len(base) == ("autopilot" in names) and all(l.get_linestyle() == "--" for l in base)
        # nothing else of another controller in this panel: the curves do not hide each other
        assert {l.get_label() for l in ax.lines} <= {name, "autopilot", "reference", "load change"}
    # the altitude panels share one y axis, so they compare at a glance
    assert len({ax.get_ylim() for ax in alt}) == 1
