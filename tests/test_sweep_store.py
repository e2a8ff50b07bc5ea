"""output.sweep_store.write_sweep: the figures of a sweep whose results did not change are kept, not drawn again
(a resumed sweep), and drawn again as soon as anything they show changes."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import json  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from fbl_cli.output import sweep_store as sr  # noqa: E402
from fbl_cli.schema import RankingWeights, Sweep  # noqa: E402
from fbl_cli.schema.load import load_study  # noqa: E402
from fbl_cli.sweep.grid import define_sweep  # noqa: E402
from fbl_cli.sweep.run import SweepResult  # noqa: E402
from fbl_cli.sweep.worker import ConfigurationResult, metric_columns  # noqa: E402

PATTERNS = ("FFR-RR", "RRR-RR", "FRF-FF")


def _result(study) -> SweepResult:
    """Three stored configurations with made-up metrics and torques (the figures are under test, not physics)."""
    definition = define_sweep(study, ",".join(PATTERNS))
    results = []
    t = np.linspace(0.0, 2.0, 401)
    for k, task in enumerate(definition.tasks):
        m = {c: 0.0 for c in metric_columns()}
        m.update({"rigid_mass [kg]": 0.05 * (k + 1), "peak_torque [N m]": 0.3 + 0.2 * k,
                  "residual_vibration [m]": 1e-9 * (3 - k), "feasible [-]": 1.0})
        frame = pd.DataFrame({"time [s]": t, "driving_torque [N m]": (0.3 + 0.2 * k) * np.sin(np.pi * t)})
        results.append(ConfigurationResult(task.key, task.order, task.pattern, task.values, task.hash, True, "ok",
                                           m, frame))
    return SweepResult(True, "ok", definition, results)


@pytest.fixture()
def swept(tmp_path):
    study = load_study("studies/thesis.yaml")
    result = _result(study)
    for r in result.results:
        sr.write_result(tmp_path, r)
    return tmp_path, result


def _stamps(out):
    return {p.name: p.stat().st_mtime_ns for p in sorted(out.glob("*.png")) + sorted(out.glob("*.svg"))}


def test_unchanged_figures_are_kept_and_changed_ones_drawn(swept):
    out, result = swept
    _, _, first = sr.write_sweep(out, result, "h", "local", 1)
    drawn = _stamps(out)
    assert sorted(drawn) == sorted(f"{n}.png" for n in sr.FIGURES)
    inputs = json.loads((out / "manifest.json").read_text())[sr.FIGURE_INPUTS]
    assert len(inputs) == 64
    _, _, again = sr.write_sweep(out, result, "h", "local", 1)  # resumed: same results, same figures
    assert _stamps(out) == drawn and [p.name for p in again] == [p.name for p in first]
    assert json.loads((out / "manifest.json").read_text())[sr.FIGURE_INPUTS] == inputs
    assert sr.written_list(out, again) == sr.written_list(out, first)
    # other ranking weights: the scores and ranks change, so every figure is drawn again
    study = result.definition.study
    weighted = study.model_copy(update={"sweep": Sweep(ranking=RankingWeights(rigid_mass=0.0))})
    sr.write_sweep(out, _result(weighted), "h", "local", 1)
    redrawn = _stamps(out)
    assert all(redrawn[name] > drawn[name] for name in drawn)
    (out / "pareto.png").unlink()  # one missing: drawn again
    sr.write_sweep(out, _result(weighted), "h", "local", 1)
    assert (out / "pareto.png").is_file() and _stamps(out)["torque.png"] > redrawn["torque.png"]


def test_a_format_asked_for_is_drawn_and_one_no_longer_asked_for_removed(swept):
    out, result = swept
    sr.write_sweep(out, result, "h", "local", 1)
    sr.write_sweep(out, result, "h", "local", 1, svg=True)
    assert sorted(p.name for p in out.glob("*.svg")) == sorted(f"{n}.svg" for n in sr.FIGURES)
    stamps = _stamps(out)
    sr.write_sweep(out, result, "h", "local", 1)  # PNG only: the SVGs of the last run go, as write_plots leaves it
    assert not list(out.glob("*.svg")) and _stamps(out) != stamps


def test_a_store_that_keeps_torques_reads_each_as_the_file_gives_it(tmp_path):
    """``SweepFolder(keep_torques=True)`` reads each successful configuration's torque series from its file as it
    is stored (while the workers run); the figure then gets exactly the series read from the files at the end."""
    study = load_study("studies/thesis.yaml")
    result = _result(study)
    failed = result.results[2]
    result.results[2] = ConfigurationResult(failed.key, failed.order, failed.pattern, failed.values, failed.hash,
                                            False, "injected")
    store = sr.SweepFolder(tmp_path, keep_torques=True)
    for r in result.results:
        store.save(r)
    table, _ = sr.summary_table(result.results, RankingWeights())
    later = sr.read_torques(tmp_path, table)
    assert sorted(store.torques) == sorted(later) == sorted(r.key for r in result.results[:2])
    for key, (t, tau) in sr.read_torques(tmp_path, table, store.torques).items():
        assert np.array_equal(t, later[key][0]) and np.array_equal(tau, later[key][1])
    plain = sr.SweepFolder(tmp_path / "plain")
    plain.save(_result(study).results[0])
    assert not plain.torques  # not asked for: nothing read back
