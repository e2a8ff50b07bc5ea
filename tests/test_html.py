"""`fbl report` end to end on small run folders made by real runs (tests/report_runs.py): the HTML's
sections, figures (the files' own bytes), table rows against the CSV files, no network address,
the study's modes against the sweep's, the recommendation against what `fbl sweep` printed, the
Markdown summary, and bad input.
"""

from __future__ import annotations

import base64
import csv
import html
import re
from html.parser import HTMLParser
from pathlib import Path

import pandas as pd
import pytest
import yaml
from click.testing import CliRunner
from report_runs import make_runs

from fbl_cli.output import html as html_report
from fbl_cli.cli.common import EXIT_BAD_INPUT
from fbl_cli.cli.main import main
from fbl_cli.schema.load import load_study
from fbl_cli.dynamics.study_facts import study_facts
from fbl_cli.mechanism.motion import Reference
from fbl_cli.output.run_folders import find_runs

SECTIONS = ["study", "sweep", "configurations", "control", "provenance"]


class Page(HTMLParser):
    """Section ids, image sources, iframes, script/link tags and the body rows of each table with an id."""

    def __init__(self):
        super().__init__()
        self.sections, self.images, self.iframes, self.scripts, self.links = [], [], [], [], []
        self.rows: dict[str, int] = {}
        self._table, self._body = None, False
        self.pre: list[str] = []
        self._in_pre = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "section":
            self.sections.append(a.get("id"))
        elif tag == "img":
            self.images.append(a.get("src", ""))
        elif tag == "iframe":
            self.iframes.append(a.get("srcdoc", ""))
        elif tag == "script":
            self.scripts.append(a)
        elif tag == "link":
            self.links.append(a)
        elif tag == "table":
            self._table = a.get("id")
        elif tag == "tbody":
            self._body = True
        elif tag == "tr" and self._body and self._table:
            self.rows[self._table] = self.rows.get(self._table, 0) + 1
        elif tag == "pre":
            self._in_pre = True
            self.pre.append("")

    def handle_endtag(self, tag):
        if tag == "table":
            self._table = None
        elif tag == "tbody":
            self._body = False
        elif tag == "pre":
            self._in_pre = False

    def handle_data(self, data):
        if self._in_pre:
            self.pre[-1] += data


def parse(text: str) -> Page:
    page = Page()
    page.feed(text)
    return page


def csv_rows(path: Path) -> int:
    with path.open(newline="", encoding="utf-8") as handle:
        return len(list(csv.DictReader(handle)))


def invoke(*args):
    return CliRunner().invoke(main, ["report", *[str(a) for a in args]], catch_exceptions=False)


@pytest.fixture(scope="session")
def runs(tmp_path_factory):
    """(study, results folder, base folder) of the small runs."""
    base = tmp_path_factory.getbasetemp() / "report_runs"
    study, results = make_runs(base)
    return study, results, base


@pytest.fixture(scope="module")
def report(runs, tmp_path_factory):
    """The report of every run folder with --study, its HTML text and parsed page."""
    study, results, _ = runs
    out = tmp_path_factory.mktemp("report") / "report.html"
    res = invoke(results, "--study", study, "--out", out)
    assert res.exit_code == 0, res.output
    text = out.read_text(encoding="utf-8")
    return out, text, parse(text), res.output


def test_every_section_figure_and_table_row_is_in_the_page(runs, report):
    _, results, _ = runs
    out, text, page, printed = report
    assert page.sections == SECTIONS
    folders = [results / "sweep", results / "FFR-RR" / "simulate", results / "FFR-RR" / "modes",
               results / "FFR-RR" / "control"]
    pngs = sorted(p for f in folders for p in f.glob("*.png"))
    assert len(pngs) == 4 + 2 + 1 + 4  # sweep 4, torque + deflection, mode shapes, tracking/torque/deflection/loop margins
    assert len(page.images) == len(pngs)
    embedded = sorted(base64.b64decode(src.split(",", 1)[1]) for src in page.images)
    assert all(src.startswith("data:image/png;base64,") for src in page.images)
    assert embedded == sorted(p.read_bytes() for p in pngs)  # the files themselves, each once
    assert page.rows["sweep-summary"] == csv_rows(results / "sweep" / "summary.csv") == 3
    assert page.rows["control-summary"] == csv_rows(results / "FFR-RR" / "control" / "control_summary.csv") + 1
    assert len(page.iframes) == 1 and "anim-slider" in page.iframes[0]  # the animation, inline
    assert "wrote" in printed and out.with_suffix(".md").is_file()


def test_the_sweep_summary_opens_in_rank_order_with_the_rank_first(runs, report):
    _, results, _ = runs
    _, text, _, _ = report
    table = re.search(r'<table class="sortable" id="sweep-summary">(.*?)</table>', text, re.S).group(1)
    heads = re.findall(r"<th(\s[^>]*)?>(.*?)</th>", table)
    assert [h.replace("<wbr>", "") for _, h in heads[:3]] == ["rank [-]", "score [-]", "config"]
    assert 'aria-sort="ascending"' in heads[0][0]  # the header says how the rows stand (a click: descending)
    rows = re.findall(r"<tr( class=\"highlight\")?>(.*?)</tr>", table.split("<tbody>")[1])
    first = [re.match(r'<td[^>]*data-value="([^"]*)"', cells).group(1) for _, cells in rows]
    ranks = [float(v) for v in first if v != ""]
    assert ranks == sorted(ranks) and ranks[0] == 1.0 and first[len(ranks):] == [""] * (len(first) - len(ranks))
    summary = pd.read_csv(results / "sweep" / "summary.csv")
    assert len(ranks) == summary["rank [-]"].notna().sum() and len(first) == len(summary) and len(ranks) < len(first)
    assert [mark for mark, _ in rows].index(' class="highlight"') == 0  # the recommended, rank 1, first


def test_nothing_is_fetched_from_the_network(report):
    _, text, page, _ = report
    everything = text + "".join(html.unescape(s) for s in page.iframes)
    assert not re.search(r"""(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", everything, re.I)
    assert not re.search(r"url\(\s*['\"]?(?:https?:)?//", everything, re.I)
    assert not page.links and all("src" not in s for s in page.scripts)
    assert "<link" not in html.unescape(page.iframes[0])  # to_jshtml's stylesheet link was dropped


def test_the_study_section_modes_agree_with_the_sweep(runs):
    """Trim at the pose (fbl modes) against the sweep's inverse-dynamics start and polished target pose."""
    study, results, _ = runs
    st = load_study(study)
    facts = study_facts(st, Path(study), Reference.from_schema(st.reference))
    with (results / "sweep" / "summary.csv").open(newline="", encoding="utf-8") as handle:
        row = next(r for r in csv.DictReader(handle) if r["pattern"] == facts.pattern)
    for pose in facts.poses:
        assert pose.success, pose.message
        for k, f in enumerate(pose.frequencies):
            assert f == pytest.approx(float(row[f"f{k + 1}_{pose.name} [Hz]"]), rel=1e-5)
        assert pose.unstable_poles == int(float(row[f"unstable_poles_{pose.name} [-]"]))
        assert pose.max_growth_rate == pytest.approx(float(row[f"max_growth_rate_{pose.name} [1/s]"]),
                                                     rel=1e-5, abs=1e-9)
    assert facts.poses[0].unstable_poles == 1 and facts.poses[1].unstable_poles == 0  # toggle home, stable target


def test_the_recommendation_is_the_one_fbl_sweep_printed(runs, report):
    _, _, base = runs
    page = report[2]
    printed = (base / "sweep.out").read_text(encoding="utf-8")
    recommendation = next(p for p in page.pre if p.startswith("recommended:"))
    assert recommendation.strip() in printed
    assert "FFR-RR" in recommendation and "infeasible" in recommendation  # the thesis's choice breaks 3 N m
    assert "peak torque" in report[1] and "&gt; limit 3 N m" in report[1]  # the infeasible table's reason


def test_provenance_checks_the_study_hash(runs, report, tmp_path):
    study, results, _ = runs
    assert "same as --study" in report[1]
    other = yaml.safe_load(study.read_text(encoding="utf-8"))
    other["r1_spring"]["damping"] = 2.0e5
    path = tmp_path / "other.yaml"
    path.write_text(yaml.safe_dump(other), encoding="utf-8")
    out = tmp_path / "r.html"
    assert invoke(results / "sweep", "--study", path, "-o", out).exit_code == 0
    text = out.read_text(encoding="utf-8")
    assert "differs from --study" in text and "same as --study" not in text


def test_markdown_summary_links_figures_that_exist(runs, report):
    _, results, _ = runs
    md = report[0].with_suffix(".md")
    text = md.read_text(encoding="utf-8")
    for heading in ("## Study", "## Sweep", "## Simulated configurations", "## Closed-loop control", "## Provenance"):
        assert f"\n{heading}\n" in text
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert len(links) == 11 and all((md.parent / link).is_file() for link in links)
    configs = [line for line in text.splitlines() if re.match(r"\| (\d+|n/a) \| \w{3}-\w{2}-[0-9a-f]{12} \|", line)]
    assert len(configs) == csv_rows(results / "sweep" / "summary.csv")


def test_without_a_study_the_default_output_sits_in_the_common_folder(runs):
    _, results, _ = runs
    res = invoke(results / "sweep", results / "FFR-RR" / "control")
    assert res.exit_code == 0, res.output
    out = results / "report.html"
    page = parse(out.read_text(encoding="utf-8"))
    assert page.sections == SECTIONS and "sweep-summary" in page.rows and "control-summary" in page.rows
    assert "No study file given" in out.read_text(encoding="utf-8")
    assert len(page.images) == 4 + 4  # sweep 4; control: tracking, torque, deflection, loop margins
    out.unlink()
    out.with_suffix(".md").unlink()


def test_an_unreadable_file_is_listed_and_the_rest_reported(runs, tmp_path):
    _, results, _ = runs
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metrics.json").write_text("{not json", encoding="utf-8")
    out = tmp_path / "r.html"
    res = invoke(results / "FFR-RR" / "control", broken, "-o", out)
    assert res.exit_code == 0 and "warning:" in res.output and "metrics.json: unreadable: " in res.output
    assert "broken/metrics.json: unreadable: " in out.read_text(encoding="utf-8")


@pytest.mark.parametrize("make", ["missing", "empty"])
def test_bad_run_dir_is_one_line_exit_2(tmp_path, make):
    target = tmp_path / "runs"
    if make == "empty":
        target.mkdir()
    res = invoke(target, "-o", tmp_path / "r.html")
    assert res.exit_code == EXIT_BAD_INPUT and len(res.output.strip().splitlines()) == 1
    assert "RUN_DIR" in res.output and not (tmp_path / "r.html").exists()


def test_an_animation_that_loads_from_the_network_is_not_embedded(tmp_path):
    page = tmp_path / "x_animation.html"
    page.write_text('<script src="https://example.org/a.js"></script><div>frames</div>', encoding="utf-8")
    assert "not embedded" in html_report.animation_html(page) and "iframe" not in html_report.animation_html(page)
    page.write_text('<link rel="stylesheet" href="https://cdn.example/x.css"><div>frames</div>', encoding="utf-8")
    inline = html.unescape(html_report.animation_html(page))
    assert "<iframe" in inline and "frames" in inline and "https:" not in inline


def test_find_runs_knows_folders_by_their_files(runs):
    _, results, _ = runs
    found = find_runs([results, results / "sweep"])  # a folder given twice is read once
    assert sorted(f.kind for f in found.folders) == ["control", "modes", "simulate", "sweep"]
    assert [[f.kind for f in g] for g in found.groups()] == [["simulate", "modes"]]
    assert found.problems == []
