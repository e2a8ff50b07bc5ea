"""`fbl sweep` on a generic (`mechanism:`) study: patterns over its links, its own columns, against `fbl simulate`.

References: each pattern's `fbl simulate -p` run (an independent run of the same configuration, full
precision in metrics.json), the links' masses in closed form (density x width x thickness x length), and for
the six-bar a sweep stored before generic studies were swept (tests/reference/sweep_summary_thesis_*.csv).
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import yaml
from click.testing import CliRunner

from fbl_cli.cli.main import main
from fbl_cli.dynamics.inverse import run_inverse_dynamics
from fbl_cli.output.sweep_plots import table_links
from fbl_cli.output.sweep_store import write_series
from fbl_cli.schema import LINK_NAMES
from fbl_cli.schema.load import load_study
from fbl_cli.sweep.worker import NO_MOTOR, generic_metric_columns

ROOT = Path(__file__).resolve().parents[1]
SLIDER_CRANK = ROOT / "studies" / "slider_crank_flexible.yaml"
THESIS = ROOT / "studies" / "thesis.yaml"
SIXBAR_BEFORE = ROOT / "tests" / "reference" / "sweep_summary_thesis_FFR-RR_RRR-RR.csv"


def _runner() -> CliRunner:
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:
        return CliRunner()


def _short_slider_crank(tmp_path: Path) -> Path:
    """The slider-crank example, both links flexible-capable (crank, rod: 4 patterns), a 0.05 s move, 4 units."""
    data = yaml.safe_load(SLIDER_CRANK.read_text())
    data["mechanism"]["links"][1]["lpm_units"] = 4
    data["reference"]["segments"] = [{"target": 0.5, "duration": 0.04, "hold": 0.01, "profile": "trapezoidal",
                                      "accel_fraction": 0.25}]
    data["integrator"]["step"] = 2.0e-4
    path = tmp_path / "slider_crank_short.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def generic_sweep(tmp_path_factory):
    """The short slider-crank swept over its 4 patterns, and `fbl simulate -p RR` and `-p FF` of it."""
    tmp = tmp_path_factory.mktemp("generic_sweep")
    study = _short_slider_crank(tmp)
    runner = _runner()
    swept = runner.invoke(main, ["sweep", str(study), "-j", "1", "-o", str(tmp / "sweep")])
    simulated = {p: runner.invoke(main, ["simulate", str(study), "-p", p, "-q", "-o", str(tmp / p)])
                 for p in ("RR", "FF")}
    return study, tmp / "sweep", swept, {p: tmp / p for p in simulated}, simulated


def _stored_metrics(out: Path, pattern: str) -> dict:
    """The full-precision metrics of a sweep configuration (its configs/<key>/result.json)."""
    table = pd.read_csv(out / "summary.csv")
    key = table.loc[table["pattern"] == pattern, "config"].item()
    return json.loads((out / "configs" / key / "result.json").read_text())["metrics"]


def test_a_generic_sweep_writes_one_row_per_pattern_and_the_run_folder(generic_sweep):
    study_path, out, swept, _, _ = generic_sweep
    assert swept.exit_code == 0, swept.output + (swept.stderr or "")
    table = pd.read_csv(out / "summary.csv", keep_default_na=False)
    assert table["pattern"].tolist() == ["RR", "RF", "FR", "FF"]  # crank, rod: binary, the first link first
    assert (table["status"] == "ok").all()
    study = load_study(study_path)
    metrics = [c for c in table.columns if c not in ("config", "pattern", "status", "score [-]", "rank [-]",
                                                     "pareto [-]", "message")]
    assert metrics == generic_metric_columns(study)
    assert not {"torque_over_limit [N m]", "hold_settled [-]", "r1_tension_rate [N/s]"} & set(table.columns)
    assert (table["motor_sizing [-]"] == NO_MOTOR).all()  # a named reason, not nan or 0
    assert sorted(table["rank [-]"].astype(int)) == [1, 2, 3, 4]
    for key in table["config"]:
        assert {"result.json", "timeseries.csv", "coordinates.npz"} <= {p.name for p in (out / "configs" / key).iterdir()}
    assert {"manifest.json", "torque.png", "deflection_heatmap.png", "pareto.png", "ranking.png"} <= {
        p.name for p in out.iterdir()}
    assert "FFR-RR" not in swept.output  # no verdict on the thesis's choice beside another mechanism
    assert table_links(table) == ["crank", "rod"]  # the heatmap's columns


def test_generic_sweep_torque_and_deflection_equal_fbl_simulate(generic_sweep):
    """RR's peak and RMS driving torque and FF's per-link peak deflection and residual vibration equal those of
    `fbl simulate -p` of the same pattern, to round-off; a rigid link's deflection metrics are 0."""
    _, out, swept, folders, simulated = generic_sweep
    assert swept.exit_code == 0 and all(r.exit_code == 0 for r in simulated.values())
    for pattern, keys in (("RR", ["peak_torque [N m]", "rms_torque [N m]"]),
                          ("FF", ["peak_torque [N m]", "peak_deflection_crank [m]", "peak_deflection_rod [m]",
                                  "residual_vibration_rod [m]", "rms_deflection_rod [m]"])):
        alone = json.loads((folders[pattern] / "metrics.json").read_text())["metrics"]
        swept_metrics = _stored_metrics(out, pattern)
        for key in keys:
            assert swept_metrics[key] == pytest.approx(alone[key], rel=1e-12, abs=0.0), (pattern, key)
    assert _stored_metrics(out, "FF")["peak_deflection_rod [m]"] > 1e-6  # the rod does bend
    rf = _stored_metrics(out, "RF")
    assert rf["peak_deflection_crank [m]"] == 0.0 and rf["peak_deflection_rod [m]"] > 0.0


def test_generic_sweep_masses_are_the_links_closed_form(generic_sweep):
    """rigid_mass and flexible_mass split the links' masses rho w t L by the pattern (crank 13.5 g, rod 16.2 g)."""
    _, out, _, _, _ = generic_sweep
    crank, rod = 2700.0 * 0.01 * 0.01 * 0.05, 2700.0 * 0.004 * 0.01 * 0.15
    expected = {"RR": (crank + rod, 0.0), "RF": (crank, rod), "FR": (rod, crank), "FF": (0.0, crank + rod)}
    for pattern, (rigid, flexible) in expected.items():
        m = _stored_metrics(out, pattern)
        assert (m["rigid_mass [kg]"], m["flexible_mass [kg]"]) == pytest.approx((rigid, flexible), abs=1e-15)


def test_six_bar_sweep_unchanged(tmp_path):
    """The thesis study's sweep of FFR-RR and RRR-RR: summary.csv byte for byte as stored before generic studies
    could be swept, and a configuration's timeseries.csv the bytes of its own inverse-dynamics run."""
    result = _runner().invoke(main, ["sweep", str(THESIS), "--patterns", "FFR-RR,RRR-RR", "-j", "1",
                                     "-o", str(tmp_path / "s")])
    assert result.exit_code == 0, result.output + (result.stderr or "")
    assert (tmp_path / "s" / "summary.csv").read_bytes() == SIXBAR_BEFORE.read_bytes()
    table = pd.read_csv(tmp_path / "s" / "summary.csv")
    assert table_links(table) == list(LINK_NAMES)
    key = table.loc[table["pattern"] == "RRR-RR", "config"].item()
    alone = run_inverse_dynamics(load_study(THESIS), "RRR-RR", mode_count=3)
    write_series(alone.frame, tmp_path / "alone.csv")
    assert (tmp_path / "s" / "configs" / key / "timeseries.csv").read_bytes() == (tmp_path / "alone.csv").read_bytes()


def test_fbl_report_reads_a_generic_sweep_folder(generic_sweep, tmp_path):
    """`fbl report` on the generic sweep's folder: exit 0, a row per pattern, the recommendation without a
    verdict on the six-bar thesis's FFR-RR."""
    _, out, swept, _, _ = generic_sweep
    assert swept.exit_code == 0
    result = _runner().invoke(main, ["report", str(out), "-o", str(tmp_path / "report")])
    assert result.exit_code == 0, result.output + (result.stderr or "")
    text = (tmp_path / "report.md").read_text()
    for pattern in ("RR", "RF", "FR", "FF"):
        assert f"| {pattern} | ok |" in text
    assert "recommended: " in text and "FFR-RR was not in this sweep" not in text


def test_a_grid_axis_over_a_generic_studys_field(generic_sweep, tmp_path):
    """`--grid mechanism.links.1.lpm_units=2,4` (the rod's units) beside the pattern: a row per pattern and
    value; the 4-unit point is the study's own configuration (same key), with the same metrics as the sweep
    without the axis, and the 2-unit rod's peak deflection differs from it."""
    study, out, _, _, _ = generic_sweep
    grid = tmp_path / "grid"
    result = _runner().invoke(main, ["sweep", str(study), "--patterns", "RF", "--grid",
                                     "mechanism.links.1.lpm_units=2,4", "-j", "1", "-o", str(grid)])
    assert result.exit_code == 0, result.output + (result.stderr or "")
    table = pd.read_csv(grid / "summary.csv")
    assert table["mechanism.links.1.lpm_units [-]"].tolist() == [2, 4]
    base = pd.read_csv(out / "summary.csv").set_index("pattern").loc["RF"]
    four = table[table["mechanism.links.1.lpm_units [-]"] == 4].iloc[0]
    assert four["config"] == base["config"]

    def stored(folder: Path, key: str) -> dict:
        return json.loads((folder / "configs" / key / "result.json").read_text())["metrics"]

    assert stored(grid, four["config"]) == stored(out, base["config"])
    two = table[table["mechanism.links.1.lpm_units [-]"] == 2].iloc[0]
    assert stored(grid, two["config"])["peak_deflection_rod [m]"] != stored(out, base["config"])["peak_deflection_rod [m]"]



def test_a_generic_study_without_links_is_refused_in_one_line(tmp_path):
    """studies/fourbar.yaml gives bodies, no links: nothing to make rigid or flexible (exit 2, nothing written)."""
    result = _runner().invoke(main, ["sweep", str(ROOT / "studies" / "fourbar.yaml"), "-o", str(tmp_path / "s")])
    errors = [ln for ln in (result.stderr or result.output).splitlines() if ln.startswith("error")]
    assert result.exit_code == 2 and len(errors) == 1 and "no links" in errors[0], result.output
    assert not (tmp_path / "s").exists()


def test_a_slide_driven_generic_study_has_force_columns_and_ranks_without_torque():
    """Driven along a prismatic joint, the driving load is a force: peak_force [N], rms_force [N], no torque
    column; the ranking then weighs the objectives it has (rigid mass, residual vibration)."""
    from fbl_cli.schema import RankingWeights, Study
    from fbl_cli.sweep.ranking import rank

    data = yaml.safe_load(SLIDER_CRANK.read_text())
    data["mechanism"]["drivers"] = [{"name": "push", "joint": "rail"}]
    cols = generic_metric_columns(Study.model_validate(data))
    assert {"peak_force [N]", "rms_force [N]", "energy [J]"} <= set(cols) and "peak_torque [N m]" not in cols
    table = pd.DataFrame({"rigid_mass [kg]": [0.0, 0.03], "residual_vibration [m]": [2e-6, 0.0],
                          "peak_force [N]": [5.0, 4.0]})
    ranking = rank(table, RankingWeights())
    assert ranking.success and list(ranking.contributions.columns) == ["rigid_mass", "residual_vibration"]


def test_a_closed_loop_weight_without_control_is_refused_before_the_sweep(tmp_path):
    """sweep.ranking.control_settling_time > 0 without --control: refused in one line naming the field (the
    ranking would have no such column), exit 2, nothing written."""
    data = yaml.safe_load(THESIS.read_text())
    data.setdefault("sweep", {})["ranking"] = {"peak_torque": 1.0, "control_settling_time": 1.0}
    path = tmp_path / "weighted.yaml"
    path.write_text(yaml.safe_dump(data))
    result = _runner().invoke(main, ["sweep", str(path), "--patterns", "RRR-RR", "-o", str(tmp_path / "s")])
    errors = [ln for ln in (result.stderr or result.output).splitlines() if ln.startswith("error")]
    assert result.exit_code == 2 and len(errors) == 1, result.output
    assert "sweep.ranking.control_settling_time" in errors[0] and "--control" in errors[0]
    assert not (tmp_path / "s").exists()
