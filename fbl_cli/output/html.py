"""`fbl report`: one self-contained HTML file of the study, the sweep, each simulated configuration,
the control comparison and the provenance; figures embedded (base64), inline CSS and a small inline
script that sorts tables; nothing is fetched from the network. `fbl_cli.output.markdown` says the same in text.
"""

from __future__ import annotations

import base64
import html
import math
import re
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from fbl_cli.control.run import THESIS_TARGETS
from fbl_cli.sweep.ranking import OBJECTIVES, THESIS_CHOICE
from fbl_cli.output.files import atomic_write_text
from fbl_cli.output.player import offline
from fbl_cli.dynamics.study_facts import StudyFacts
from fbl_cli.output.run_folders import FoundRun, RunSet, infeasible, mass_note, sweep_ranking
from fbl_cli.schema import LINK_NAMES, RankingWeights
from fbl_cli.schema.sixbar import Links
from fbl_cli.output.provenance import versions
from fbl_cli.output import sweep_text

NA = "n/a"  # a cell whose value is missing: not computed, not reached, or no such mode
SWEEP_KEYS = ("status", "rigid_mass [kg]", "peak_torque [N m]", "rms_torque [N m]",
              "residual_vibration [m]", "peak_deflection [m]", "quasi_static_drift [m]", "settling_time [s]",
              "peak_torque_with_rotor [N m]", "continuous_torque_ratio [-]", "feasible [-]",
              "f1_home [Hz]", "unstable_poles_home [-]", "f1_target [Hz]", "unstable_poles_target [-]",
              "score [-]", "rank [-]", "pareto [-]")
SWEEP_LEAD = ("rank [-]", "score [-]")  # the summary's first columns


def rank_order(table: pd.DataFrame) -> pd.DataFrame:
    """The summary's rows by rank, 1 first; the unranked (infeasible, failed) after them in sweep order."""
    if "rank [-]" not in table.columns:
        return table
    rank = pd.to_numeric(table["rank [-]"], errors="coerce").astype(float)
    return table.assign(_rank=rank).sort_values("_rank", na_position="last", kind="stable").drop(columns="_rank")


CONTROL_KEYS = ("controller", "status", "step1_rise_time [s]", "step2_rise_time [s]", "step1_settling_time [s]",
                "step2_settling_time [s]", "step1_overshoot [%]", "step2_overshoot [%]", "peak_applied_torque [N m]",
                "time_saturated [s]", "right_branch [-]", "vibration_suppression_time [s]",
                "meets_thesis_targets [-]")
SIMULATE_KEYS = ("peak_torque [N m]", "rms_torque [N m]", "peak_deflection [m]", "residual_vibration [m]",
                 "quasi_static_drift [m]", "hold_settled [-]", "peak_torque_with_rotor [N m]", "feasible [-]",
                 "infeasible_reason [-]")
EXTERNAL = re.compile(r"""(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", re.I)

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;margin:0 auto;max-width:1280px;padding:0 1.2em 3em;
color:#1d2430;line-height:1.45}
header{border-bottom:2px solid #2d5c8a;margin-bottom:1em}
nav a{margin-right:1.2em}
h1{font-size:1.6em;margin:.6em 0 .2em}h2{border-bottom:1px solid #c9d3de;padding-bottom:.2em;margin-top:1.6em}
h3{margin-top:1.3em}h4{margin:1em 0 .3em}
.wrap{overflow-x:auto;max-width:100%}
table{border-collapse:collapse;font-size:.84em;margin:.4em 0 1em}
th,td{border:1px solid #c9d3de;padding:.2em .5em;text-align:right;white-space:nowrap}
th{background:#eef2f6;position:sticky;top:0;white-space:normal;vertical-align:bottom}
td.text,th.text{text-align:left}
table.sortable th{cursor:pointer;user-select:none}
table.sortable th[aria-sort=ascending]::after{content:" \\25B2"}
table.sortable th[aria-sort=descending]::after{content:" \\25BC"}
tr.highlight td{background:#fff6d6}
figure{margin:1em 0;display:inline-block;max-width:100%;vertical-align:top}
figure img{max-width:100%;border:1px solid #dde3ea}
figcaption{font-size:.8em;color:#5a6675}
pre{background:#f6f8fa;padding:.8em;overflow-x:auto;font-size:.82em}
.note{color:#5a6675;font-size:.9em}.bad{color:#a22}.good{color:#1a7a3a}
iframe.animation{width:100%;height:640px;border:1px solid #dde3ea}  /* until loaded: then its page's height */
"""

SCRIPT = """
(function(){
  function key(cell){
    var v = cell.hasAttribute('data-value') ? cell.getAttribute('data-value') : cell.textContent.trim();
    var n = Number(v);
    return {empty: v === '', num: v !== '' && isFinite(n), n: n, s: v.toLowerCase()};
  }
  function sort(table, col, th){
    var asc = th.getAttribute('aria-sort') !== 'ascending';
    table.querySelectorAll('th').forEach(function(h){ h.removeAttribute('aria-sort'); });
    th.setAttribute('aria-sort', asc ? 'ascending' : 'descending');
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function(a, b){
      var x = key(a.cells[col]), y = key(b.cells[col]);
      if (x.empty || y.empty) { return x.empty - y.empty; }  /* missing values last either way */
      var d = (x.num && y.num) ? x.n - y.n : (x.num !== y.num ? (x.num ? -1 : 1) : x.s.localeCompare(y.s));
      return asc ? d : -d;
    });
    rows.forEach(function(r){ body.appendChild(r); });
  }
  document.querySelectorAll('table.sortable').forEach(function(table){
    table.querySelectorAll('thead th').forEach(function(th, col){
      th.title = 'sort by this column';
      th.addEventListener('click', function(){ sort(table, col, th); });
    });
  });
})();
"""


# ---------------------------------------------------------------- small pieces

def esc(text) -> str:
    return html.escape(str(text), quote=True)


def fmt(value) -> str:
    """A cell's text: 4 significant digits, yes/no for flags, n/a for a missing value."""
    if value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value)):
        return NA
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.4g}"
    return str(value)


def _sort_value(value) -> str | None:
    """The number a cell sorts by ('' for missing, so it goes last), None for text."""
    if value is None or value is pd.NA:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (int, float, np.integer, np.floating)):
        return "" if math.isnan(float(value)) else repr(float(value))
    return None


def table_html(frame: pd.DataFrame, sortable: bool = True, highlight: Sequence[int] = (), table_id: str = "",
               sorted_by: str | None = None) -> str:
    """A frame as an HTML table; numeric cells carry their full value in data-value for sorting; ``sorted_by``:
    the column the rows already ascend by (its header says so, and a click sorts it the other way)."""
    numeric = [all(_sort_value(v) is not None or v == "" for v in frame[c]) for c in frame.columns]
    names = [esc(c).replace("_", "_<wbr>") for c in frame.columns]  # long names may wrap at an underscore
    head = "".join("<th" + ("" if num else ' class="text"') + (' aria-sort="ascending"' if c == sorted_by else "")
                   + f">{n}</th>" for c, n, num in zip(frame.columns, names, numeric))
    rows = []
    for k, row in enumerate(frame.itertuples(index=False)):
        cells = []
        for v in row:
            sv = _sort_value(v)
            cells.append(f'<td class="text">{esc(fmt(v))}</td>' if sv is None
                         else f'<td data-value="{sv}">{esc(fmt(v))}</td>')
        mark = ' class="highlight"' if k in highlight else ""
        rows.append(f"<tr{mark}>{''.join(cells)}</tr>")
    attrs = (' class="sortable"' if sortable else "") + (f' id="{esc(table_id)}"' if table_id else "")
    return (f'<div class="wrap"><table{attrs}><thead><tr>{head}</tr></thead>'
            f"<tbody>{''.join(rows)}</tbody></table></div>")


def _pairs(items: dict) -> pd.DataFrame:
    return pd.DataFrame({"quantity": list(items), "value": list(items.values())}, dtype=object)


def figure_html(path: Path) -> str:
    mime = "image/svg+xml" if path.suffix == ".svg" else "image/png"
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (f'<figure><img src="data:{mime};base64,{data}" alt="{esc(path.stem)}">'
            f"<figcaption>{esc(path)}</figcaption></figure>")


def animation_html(path: Path) -> str:
    """An animation HTML inline (iframe srcdoc, as tall as its page); played offline (``animation.offline``)."""
    text = offline(path.read_text(encoding="utf-8"))  # also a page written before the player was made offline
    if EXTERNAL.search(text):
        return f'<p class="bad">{esc(path)}: not embedded: it loads files from the network.</p>'
    fit = "this.style.height=(this.contentDocument.documentElement.scrollHeight+16)+'px'"  # slider and buttons too
    return (f'<iframe class="animation" title="{esc(path.stem)}" onload="{fit}" srcdoc="{esc(text)}"></iframe>'
            f"<p class=\"note\">{esc(path)}</p>")


def _section(sid: str, title: str, body: Sequence[str]) -> str:
    return f'<section id="{sid}"><h2>{esc(title)}</h2>{"".join(body)}</section>'


def _note(text: str) -> str:
    return f'<p class="note">{esc(text)}</p>'


# ---------------------------------------------------------------- sections

def pattern_legend(study=None) -> pd.DataFrame:
    """Letter position -> link -> its role (the schema's own description of the link); a generic study's links."""
    if study is not None and study.links is None:
        return pd.DataFrame([{"letter (dash not counted)": k + 1, "link": x.name,
                              "role": f"link {x.name}, {x.start} to {x.end} m"}
                             for k, x in enumerate(study.mechanism.links)])
    rows = [{"letter (dash not counted)": k + 1, "link": n, "role": Links.model_fields[n].description.split(" (")[0]}
            for k, n in enumerate(LINK_NAMES)]
    return pd.DataFrame(rows)


def legend_text(study=None) -> str:
    """How a pattern reads: the six-bar's (LEGEND_TEXT) or a generic study's, one letter per link in order."""
    if study is not None and study.links is None:
        return ("A pattern names each of the mechanism's links flexible (F) or rigid (R), one letter per link in "
                "the order the study gives them.")
    return LEGEND_TEXT


LEGEND_TEXT = ("A pattern such as FFR-RR names each link flexible (F) or rigid (R): three letters for a, b, c, "
               "a dash, two for r, r1. FFR-RR: a and b flexible, c, r and r1 rigid.")


def study_section(facts: StudyFacts | None, runs: RunSet) -> str:
    st = facts.study if facts is not None else None
    body = [f"<p>{esc(legend_text(st))}</p>", table_html(pattern_legend(st), sortable=False)]
    if facts is None:
        body.append(_note("No study file given (fbl report --study FILE): the links table, the model size and the "
                          "modes at the home and target poses are computed from it."))
        return _section("study", "Study", body)
    st = facts.study
    body.insert(0, f"<p><b>{esc(st.name)}</b> ({esc(facts.path)}), pattern <b>{esc(facts.pattern)}</b>. "
                   f"{esc(st.description)}</p>")
    six_bar = st.links is not None  # the base, r1 spring and motor are the six-bar's
    body += ["<h3>Links</h3>", table_html(facts.links, sortable=False),
             _note(f"gravity {tuple(st.gravity)} m/s^2.") if not six_bar else
             _note(f"base O_a..O_c {st.base.length:g} m; r1 spring {st.r1_spring.stiffness:g} N/m, "
                   f"{st.r1_spring.damping:g} N s/m; motor torque limit {st.motor.output_torque_limit():.4g} N m "
                   f"at the output (torque_limit {st.motor.torque_limit:g} N m read at the "
                   f"{st.motor.torque_limit_at.replace('_', ' ')}); gravity {tuple(st.gravity)} m/s^2."),
             "<h3>Model size</h3>", table_html(_pairs(facts.size), sortable=False),
             "<h3>Modes with the motor held</h3>"]
    rows = [{"pose": p.name, "motor angle [rad]": p.angle,
             **{f"f{k + 1} [Hz]": (p.frequencies[k] if k < len(p.frequencies) else math.nan) for k in range(3)},
             "unstable poles [-]": p.unstable_poles if p.success else math.nan,
             "max growth rate [1/s]": p.max_growth_rate, "stability": p.stability if p.success else p.message}
            for p in facts.poses]
    body += [table_html(pd.DataFrame(rows), sortable=False),
             _note("f1..f3: natural frequencies of the three lowest oscillatory modes (n/a: fewer exist); the "
                   "target pose is the end of the reference's first move.")]
    return _section("study", "Study", body)


def _weights(facts: StudyFacts | None) -> RankingWeights:
    return facts.study.sweep.ranking if facts is not None and facts.study.sweep is not None else RankingWeights()


def side_by_side(table: pd.DataFrame, recommended: str | None) -> pd.DataFrame:
    """The ranking's metrics of the recommended configuration beside the thesis's FFR-RR."""
    rec = table[table["config"] == recommended]
    thesis = table[(table["pattern"] == THESIS_CHOICE) & (table["status"] == "ok")]
    cols = [c for c in list(OBJECTIVES.values()) + list(sweep_text.SIZING_ROWS) + ["score [-]", "rank [-]"]
            if c in table.columns]
    out = {"metric": cols}
    if len(rec):
        out[f"recommended {rec.iloc[0]['pattern']}"] = [rec.iloc[0][c] for c in cols]
    if len(thesis):
        out[f"thesis {THESIS_CHOICE}"] = [thesis.iloc[0][c] for c in cols]
    return pd.DataFrame(out)


def sweep_body(run: FoundRun, facts: StudyFacts | None, k: int = 0) -> list[str]:
    t, m = run.table, run.doc
    ok = int((t["status"] == "ok").sum()) if len(t) else 0
    body = [f"<h3>{esc(run.path)}</h3>",
            _note(f"{len(t)} configurations, {ok} ok; {m.get('executor', NA)} executor, {m.get('jobs', NA)} jobs, "
                  f"{m.get('wall_time [s]', NA)} s wall; recommended {m.get('recommended') or 'none'}.")]
    lead = [c for c in SWEEP_LEAD if c in t.columns]  # the rank first: in view on a 1280 px screen
    keys = lead + ["config", "pattern"] + sweep_text.axis_columns(t) + [c for c in SWEEP_KEYS
                                                                         if c in t.columns and c not in lead]
    ordered = rank_order(t)
    rec = [k for k, c in enumerate(ordered["config"]) if c == m.get("recommended")]
    table_id = "sweep-summary" + (f"-{k}" if k else "")
    body += ["<h4>Summary in rank order (click a column to sort)</h4>",
             table_html(ordered[keys], highlight=rec, table_id=table_id,
                        sorted_by="rank [-]" if "rank [-]" in t.columns else None),
             f"<details><summary>all {len(t.columns)} columns of summary.csv</summary>{table_html(t)}</details>"]
    weights = _weights(facts)
    ranking, same = sweep_ranking(t, weights)
    body.append("<h4>Recommendation</h4>")
    if same:
        text = sweep_text.recommendation(t, ranking, weights, mass_note(facts.study if facts else None),
                                         thesis_study=run.doc.get("study") == "thesis")
        body.append(f"<pre>{esc(text)}</pre>")
    else:
        body.append(_note("The ranks in summary.csv come from other weights than "
                          + ("the study's" if facts else "the defaults (no --study given)")
                          + "; the file's recommendation is shown, without the reasons."))
    body.append(table_html(side_by_side(t, m.get("recommended")), sortable=False))
    bad = infeasible(t)
    body.append("<h4>Infeasible configurations</h4>")
    body.append(table_html(bad, sortable=False) if len(bad) else
                _note("None: every configuration stays within the motor's hard limits (peak torque, speed, voltage)."))
    failed = t[t["status"] != "ok"][["config", "pattern", "message"]] if len(t) else t
    if len(failed):
        body += ["<h4>Failed configurations</h4>", table_html(failed, sortable=False)]
    body += ["<h4>Plots</h4>"] + [figure_html(p) for p in run.figures]
    return body


def sweep_section(runs: RunSet, facts: StudyFacts | None) -> str:
    body = [b for k, run in enumerate(runs.of("sweep")) for b in sweep_body(run, facts, k)]
    return _section("sweep", "Sweep", body or [_note("No sweep run folder (summary.csv + manifest.json) given.")])


def _metrics_frame(doc: dict) -> pd.DataFrame:
    items = {**doc.get("metrics", {}), **doc.get("motor_sizing", {}), **doc.get("solver", {})}
    return _pairs({k: v for k, v in items.items() if not isinstance(v, (dict, list))})


def configuration_body(group: list[FoundRun], k: int) -> str:
    sim = next((f for f in group if f.kind == "simulate"), None)
    pattern = sim.doc.get("pattern") or sim.doc.get("analysis", "") if sim else ""
    title = f"{pattern} ({group[0].path.parent})" if pattern else str(group[0].path.parent)
    body = [f'<div class="config" id="config-{k}"><h3>{esc(title)}</h3>']
    for run in group:
        body.append(f"<h4>{esc(run.kind)}: {esc(run.path)}</h4>")
        if run.kind == "simulate":
            every = _metrics_frame(run.doc)
            key = every[every["quantity"].isin(SIMULATE_KEYS)]
            body += [table_html(key, sortable=False),
                     f"<details><summary>all of metrics.json</summary>{table_html(every)}</details>"]
            body += [figure_html(p) for p in run.figures]
            body += [animation_html(p) for p in run.animations] or [_note("No animation in this folder.")]
        else:
            body += [table_html(run.table), *[figure_html(p) for p in run.figures]]
    return "".join(body) + "</div>"


def configurations_section(runs: RunSet) -> str:
    body = [configuration_body(g, k) for k, g in enumerate(runs.groups())]
    return _section("configurations", "Simulated configurations",
                    body or [_note("No simulate or modes run folder given.")])


def thesis_row(columns: Sequence[str]) -> dict:
    """The thesis's targets in the control summary's columns (the check `meets_thesis_targets` applies)."""
    row = {c: "" for c in columns}  # blank: the thesis sets no target for it
    row.update({"controller": "thesis targets"})
    for c in columns:
        name = re.sub(r"^step\d_", "", c)
        if name in THESIS_TARGETS:
            row[c] = THESIS_TARGETS[name]
    return row


def control_body(run: FoundRun, k: int = 0) -> list[str]:
    t, d = run.table, run.doc
    keys = [c for c in CONTROL_KEYS if c in t.columns]
    shown = pd.concat([t[keys], pd.DataFrame([thesis_row(keys)])], ignore_index=True)
    body = [f"<h3>{esc(run.path)}</h3>",
            _note(f"pattern {d.get('pattern', NA)}, torque limit {fmt(d.get('torque_limit [N m]'))} N m at the output "
                  f"({str(d.get('torque_limit_at', NA)).replace('_', ' ')} reading). Overshoot target: at most "
                  f"{THESIS_TARGETS['overshoot [%]']:g} % (the thesis: none). n/a: not reached (not risen, not "
                  "settled) or not computed."),
            table_html(shown, highlight=[len(shown) - 1], table_id=f"control-summary{f'-{k}' if k else ''}"),
            f"<details><summary>all {len(t.columns)} columns of control_summary.csv</summary>{table_html(t)}</details>"]
    if d.get("bounds"):
        body.append(table_html(_pairs(d["bounds"]), sortable=False))
    failed = t[t["status"] != "ok"] if "status" in t.columns else t.iloc[:0]
    for _, r in failed.iterrows():
        body.append(f'<p class="bad">{esc(r["controller"])}: {esc(r["status"])}: {esc(r.get("message", ""))}</p>')
    return body + [figure_html(p) for p in run.figures]


def control_section(runs: RunSet) -> str:
    body = [b for k, run in enumerate(runs.of("control")) for b in control_body(run, k)]
    return _section("control", "Closed-loop control",
                    body or [_note("No control run folder (control_summary.csv) given: run fbl control first.")])


def provenance_rows(runs: RunSet, facts: StudyFacts | None) -> pd.DataFrame:
    rows = []
    for run in runs.folders:
        m = run.doc  # manifest.json, metrics.json, modes.json, control.json: each records its provenance
        hashed = m.get("study_hash")
        same = NA if hashed is None or facts is None else ("same as --study" if hashed == facts.hash else
                                                           "differs from --study (another study file or --set)")
        rows.append({"kind": run.kind, "folder": str(run.path), "written": run.written,
                     "command": run.command or "not recorded by the run",
                     "started": m.get("started", NA), "finished": m.get("finished", NA),
                     "computed [s]": m.get("compute_time [s]", NA),
                     "study hash": hashed or "not recorded", "hash check": same,
                     "versions": ", ".join(f"{k} {v}" for k, v in m.get("versions", {}).items()) or "not recorded"})
    return pd.DataFrame(rows)


def failures(runs: RunSet) -> list[str]:
    out = list(runs.problems)
    for run in runs.folders:
        t = run.table
        if run.kind in ("sweep", "control") and "status" in t.columns:
            name = "config" if run.kind == "sweep" else "controller"
            for _, r in t[t["status"] != "ok"].iterrows():
                out.append(f"{run.path}: {r[name]}: {r['status']}: {r.get('message', '')}")
    return out


def provenance_section(runs: RunSet, facts: StudyFacts | None, command: str, generated: str) -> str:
    own = {"generated": generated, "command": command, **{f"{k} version": v for k, v in versions().items()}}
    if facts is not None:
        own.update({"study file": str(facts.path), "study hash (sha256 of its canonical JSON)": facts.hash})
    body = ["<h3>This report</h3>", table_html(_pairs(own), sortable=False), "<h3>Run folders</h3>",
            table_html(provenance_rows(runs, facts)), "<h3>Failures</h3>"]
    fails = failures(runs)
    body.append("<ul>" + "".join(f'<li class="bad">{esc(f)}</li>' for f in fails) + "</ul>" if fails
                else _note("None: every run folder was read, every configuration and controller ran."))
    return _section("provenance", "Provenance", body)


SECTIONS = (("study", "Study"), ("sweep", "Sweep"), ("configurations", "Configurations"),
            ("control", "Control"), ("provenance", "Provenance"))


def html_report(runs: RunSet, facts: StudyFacts | None, command: str, generated: str) -> str:
    """The whole report as one HTML document."""
    names = {str(r.doc.get("study", "")) for r in runs.of("sweep")} - {""}
    name = facts.study.name if facts else ", ".join(sorted(names))
    title = f"fbl report{': ' + name if name else ''}"
    nav = "".join(f'<a href="#{sid}">{esc(label)}</a>' for sid, label in SECTIONS)
    parts = [study_section(facts, runs), sweep_section(runs, facts), configurations_section(runs),
             control_section(runs), provenance_section(runs, facts, command, generated)]
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>{esc(title)}</title>"
            f"<style>{CSS}</style></head><body><header><h1>{esc(title)}</h1><nav>{nav}</nav>"
            f"{_note(f'generated {generated} by {command}')}</header>{''.join(parts)}"
            f"<script>{SCRIPT}</script></body></html>\n")


def write_report(out: Path, html_text: str, markdown_text: str) -> list[Path]:
    """The HTML file and the Markdown summary beside it (same stem, .md), each written atomically."""
    out.parent.mkdir(parents=True, exist_ok=True)
    md = out.with_suffix(".md")
    atomic_write_text(out, html_text)
    atomic_write_text(md, markdown_text)
    return [out, md]
