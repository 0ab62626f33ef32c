"""The report's seed-reproduction section (``logtool reproduce``): the status first, the detail folded.

For each reproduce file: the count of claims per status (one line), then the
claims with their status (two columns that wrap: nothing scrolls sideways, the
status never off-screen), then the whole table (seed value, logtool's value, why)
inside ``<details>``, its status column first, then Figure 4.2's k(t), a1(t).
"""

from __future__ import annotations

from . import data as D
from . import figures as F
from . import html as H

STATUSES = ("reproduced", "partly", "not reproduced", "not comparable")
STATUS_CLASS = {"reproduced": "pass", "partly": "warn", "not reproduced": "fail", "not comparable": ""}
#: the tables of this section wrap every cell, so the page is never wider than the window
CSS = ("<style>.reproduce table { width: 100%; } .reproduce td, .reproduce td.wrap { white-space: normal; "
       "min-width: 0; } .reproduce span.status { white-space: nowrap; } .reproduce .wide { overflow-x: visible; }"
       "</style>")


def _status(r: dict) -> H.Raw:
    s = r.get("status", "")
    cls = " ".join(c for c in ("status", STATUS_CLASS.get(s, "")) if c)
    return H.Raw(f'<span class="{cls}">{H.esc(s)}</span>')


def summary_line(rows: list[dict]) -> str:
    """``"3 reproduced, 1 partly, 0 not reproduced, 2 not comparable (6 claims)."``"""
    counts = {s: sum(r.get("status") == s for r in rows) for s in STATUSES}
    return ", ".join(f"{n} {s}" for s, n in counts.items()) + f" ({len(rows)} claims)."


def _one_file(f: D.InputFile, k: int, figs) -> list[str]:
    rows = f.doc.get("rows") or []
    body = [f"<p class=\"verdict\"><b>{H.esc(f.path.name)}:</b> {H.esc(summary_line(rows))}</p>",
            H.table(["Status", "Claim", "Section"], [[_status(r), r.get("claim", ""), r.get("section", "")]
                                                     for r in rows],
                    caption="The dissertation's checkable claims and whether logtool reproduces them",
                    table_id=f"reproduce-status-{k}", text_columns=(0, 1, 2), wrap_columns=(1,))]
    detail = H.table(
        ["Status", "Claim", "Section", "Seed", "logtool", "Why"],
        [[_status(r), r.get("claim", ""), r.get("section", ""), r.get("seed_value", ""),
          r.get("logtool_value", ""), r.get("why", "")] for r in rows],
        caption=f"The claims beside logtool's values ({f.path.name})", table_id=f"reproduce-detail-{k}",
        text_columns=(0, 1, 2, 3, 4, 5), wrap_columns=(1, 3, 4, 5))
    body.append(f"<details><summary>Detail: the seed's values beside logtool's and why ({len(rows)} claims)"
                f"</summary>\n{detail}\n</details>")
    fig42 = D.figure_4_2(f)
    if fig42:
        body.append(figs.add(
            F.supervisor_trajectories(fig42["panels"], change_t_s=fig42["change_t_s"], title=fig42["title"]),
            "reproduce_k_a1", alt="supervisor k and RLS a1 across the load change", caption=fig42["caption"]))
    return body


def reproduce_section(inputs: D.ReportInputs, figs) -> str:
    """The seed-reproduction section (``<section id="reproduce">``) of every reproduce file."""
    body = [CSS, '<div class="reproduce">']
    for k, f in enumerate(inputs.reproductions):
        body += _one_file(f, k, figs)
    body.append("</div>")
    return H.section("reproduce", "Seed reproduction", body)


__all__ = ["reproduce_section", "summary_line", "STATUS_CLASS"]
