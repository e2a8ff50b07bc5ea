"""fbl sweep: grid expansion, hashing, execution (local, Dask), failures, resume, reproducibility."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from fbl_cli.sweep.grid import (Axis, SweepError, apply_values, define_sweep, expand, field_unit, parse_axis,
                                resolve_patterns)
from fbl_cli.sweep.executors import DIED, run_dask, run_local
from fbl_cli.sweep.worker import failed_result, run_configuration
from fbl_cli.sweep.run import run_sweep
from fbl_cli.cli.main import main
from fbl_cli.schema.load import load_study
from fbl_cli.schema import RankingWeights, Sweep
from fbl_cli.output.sweep_store import SweepFolder, summary_csv, summary_table

STUDIES = Path(__file__).resolve().parents[1] / "studies"
PATTERNS = ("RRR-RR", "FRF-RR", "FFR-RR")


def _tiny_data() -> dict:
    data = yaml.safe_load((STUDIES / "thesis.yaml").read_text())
    data["name"] = "tiny"
    for link in data["links"].values():
        link["lpm_units"] = 2
    data["reference"]["segments"] = [{"target": 0.5, "duration": 0.05, "hold": 0.05, "profile": "quintic"}]
    return data


@pytest.fixture(scope="module")
def tiny_path(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("study") / "tiny.yaml"
    path.write_text(yaml.safe_dump(_tiny_data()))
    return path


@pytest.fixture(scope="module")
def tiny(tiny_path):
    return load_study(tiny_path)


def _run_cli(*args):
    return CliRunner().invoke(main, ["sweep", *map(str, args)], catch_exceptions=False)


# ---------------------------------------------------------------- grid and hashing

def test_parse_axis_lists_ranges_and_flow_values():
    assert parse_axis("links.a.youngs_modulus=5e10,7e10").values == ("5e10", "7e10")
    assert parse_axis("r1_spring.stiffness=1:3:3").values == (1.0, 2.0, 3.0)
    with pytest.raises(SweepError, match=r"a range is START:STOP:N .* e\.g\. r1_spring\.stiffness=1e6:1e8:3"):
        parse_axis("r1_spring.stiffness=1e6:1e8")  # issue 16.6: the count forgotten
    assert parse_axis("gravity=[0, -9.81],[0, 0]").values == ([0, -9.81], [0, 0])
    with pytest.raises(SweepError, match="PATH=VALUE"):
        parse_axis("links.a.length")
    with pytest.raises(SweepError, match="--patterns"):
        parse_axis("pattern=FFR-RR")


def test_apply_values_names_the_field(tiny):
    st = apply_values(tiny, [("links.a.youngs_modulus", "5e10"), ("reference.segments.0.duration", 0.1)])
    assert st.links.a.youngs_modulus == 5e10 and st.reference.segments[0].duration == 0.1
    with pytest.raises(SweepError, match=r"links\.a\.length: Input should be greater than 0"):
        apply_values(tiny, [("links.a.length", -1)])
    with pytest.raises(SweepError, match=r"links\.a\.colour"):
        apply_values(tiny, [("links.a.colour", 1)])
    with pytest.raises(SweepError, match=r"reference\.segments\.7"):
        apply_values(tiny, [("reference.segments.7.duration", 1)])
    with pytest.raises(SweepError, match="is a value"):
        apply_values(tiny, [("lpm_damping.x", 1)])


def test_field_units_from_the_schema():
    assert field_unit("links.a.youngs_modulus") == "Pa"
    assert field_unit("r1_spring.stiffness") == "N/m"
    assert field_unit("reference.segments.0.duration") == "s"
    assert field_unit("links.a") == ""


def test_expand_order_and_hashes(tiny):
    axes = [Axis("r1_spring.damping", (1e4, 1e5)), Axis("lpm_damping", (1e-5, 2e-5))]
    tasks = expand(tiny, ("FFR-RR", "RRR-RR"), axes, "product")
    assert len(tasks) == 8 and [t.order for t in tasks] == list(range(8))
    assert [t.pattern for t in tasks[:4]] == ["RRR-RR"] * 4  # pattern-major, binary pattern order
    assert len({t.hash for t in tasks}) == 8
    again = expand(tiny.model_copy(update={"name": "renamed"}), ("FFR-RR", "RRR-RR"), axes, "product")
    assert [t.hash for t in again] == [t.hash for t in tasks]  # the name does not change results
    zipped = expand(tiny, ("FFR-RR",), axes, "zip")
    assert [t.values for t in zipped] == [(("r1_spring.damping", 1e4), ("lpm_damping", 1e-5)),
                                          (("r1_spring.damping", 1e5), ("lpm_damping", 2e-5))]
    with pytest.raises(SweepError, match="equal lengths"):
        expand(tiny, ("FFR-RR",), [axes[0], Axis("lpm_damping", (1.0,))], "zip")
    with pytest.raises(SweepError, match=r"lpm_units.*grid point"):
        expand(tiny, ("FFR-RR",), [Axis("links.a.lpm_units", (0,))], "product")


def test_resolve_patterns():
    assert len(resolve_patterns("all")) == 32
    assert resolve_patterns("ffr-rr,FFR-RR,rrr-rr") == ("FFR-RR", "RRR-RR")
    with pytest.raises(SweepError, match="pattern must be"):
        resolve_patterns("FFX-RR")
    with pytest.raises(SweepError, match="no pattern given"):
        resolve_patterns(",")


def test_grid_point_that_cannot_close_fails_alone(tiny):
    """A grid value that breaks the closure is a failed configuration with its reason, not a preload."""
    tasks = expand(tiny, ["RRR-RR"], [Axis("links.a.length", (0.21345374206, 0.25))], "product")
    ok, bad = (run_configuration(t) for t in tasks)
    assert ok.success
    assert not bad.success and "do not close" in bad.message


def test_study_sweep_block_validates(tiny_path, tmp_path):
    data = _tiny_data()
    data["sweep"] = {"patterns": ["frf-rr"], "grid": {"r1_spring.damping": {"start": 1e4, "stop": 1e6, "num": 3,
                                                                           "spacing": "log"}},
                     "ranking": {"energy": 2.0}}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    st = load_study(path)
    assert st.sweep.patterns == ("FRF-RR",) and st.sweep.ranking.energy == 2.0
    data["sweep"]["grid"] = {"pattern": ["FFR-RR"]}
    path.write_text(yaml.safe_dump(data))
    result = CliRunner().invoke(main, ["sweep", str(path)])
    assert result.exit_code == 2 and "sweep.grid" in result.output


def test_motor_limit_under_both_readings_and_infeasible_not_recommended(tiny):
    """Real runs: the columns follow the limit's reading, and a configuration over it is listed, not ranked."""
    from fbl_cli.sweep.worker import configuration_metrics
    from fbl_cli.mechanism.motion import Reference
    from fbl_cli.output.sweep_text import recommendation

    runs = [run_configuration(t) for t in expand(tiny, ("RRR-RR", "FFR-RR"), [], "product")]
    assert all(r.success for r in runs)
    peaks = [r.metrics["peak_torque_with_rotor [N m]"] for r in runs]
    rotor = tiny.motor.reflected_inertia() * np.max(np.abs(Reference.from_schema(tiny.reference).evaluate(
        runs[0].frame["time [s]"].to_numpy())[2]))
    for r, p in zip(runs, peaks):  # the rotor adds at most J N^2 max|qdd|
        assert r.metrics["peak_torque [N m]"] < p <= r.metrics["peak_torque [N m]"] + rotor * (1 + 1e-9)
    limit = 0.5 * (peaks[0] + peaks[1])  # between the two, read at the output; a supply that is no limit
    motor = tiny.motor.model_copy(update={"torque_limit_at": "output", "torque_limit": limit, "supply_voltage": 1e4})
    study = tiny.model_copy(update={"motor": motor})
    for r in runs:
        r.metrics = configuration_metrics(r.frame, study, r.pattern, Reference.from_schema(study.reference),
                                          r.metrics, {})  # the summary holds the run's inverse metrics
    m0, m1 = (r.metrics for r in runs)
    expected = (1.0, 0.0) if peaks[0] < peaks[1] else (0.0, 1.0)
    assert (m0["feasible [-]"], m1["feasible [-]"]) == expected
    for m, p in ((m0, peaks[0]), (m1, peaks[1])):
        assert m["torque_over_limit_output_reading [N m]"] == pytest.approx(max(0.0, p - limit), rel=1e-12)
        assert m["torque_over_limit_shaft_reading [N m]"] == pytest.approx(max(0.0, p - limit * 21.0), rel=1e-12)
        assert m["torque_over_limit [N m]"] == m["torque_over_limit_output_reading [N m]"]
    table, ranking = summary_table(runs, RankingWeights())
    bad = runs[int(np.argmax(peaks))]
    assert ranking.success and len(ranking.score) == 1 and table.loc[ranking.best, "pattern"] != bad.pattern
    text = recommendation(table, ranking, RankingWeights())
    assert f"{bad.pattern}  [{bad.key}]: peak torque" in text
    csv_text = summary_csv(table)
    assert "infeasible_reason [-]" in csv_text.splitlines()[0] and "torque_limit read at the output" in csv_text


# ---------------------------------------------------------------- execution

def killer(task):
    """A worker whose process dies (SIGKILL) on FFR-RR."""
    if task.pattern == "FFR-RR":
        os.kill(os.getpid(), signal.SIGKILL)
    return run_configuration(task)


def flaky(task):
    """A worker that reports FFR-RR failed without running it."""
    return failed_result(task, "injected failure") if task.pattern == "FFR-RR" else run_configuration(task)


def test_killed_worker_is_isolated_and_resume_computes_only_it(tiny, tmp_path):
    sweep = define_sweep(tiny, PATTERNS)
    out = tmp_path / "run"
    first = run_sweep(sweep, SweepFolder(out), lambda t, cb: run_local(t, 2, cb, worker=killer))
    status = {r.pattern: (r.success, r.message) for r in first.results}
    assert status["FFR-RR"] == (False, DIED)
    assert status["RRR-RR"][0] and status["FRF-RR"][0]
    second = run_sweep(sweep, SweepFolder(out), lambda t, cb: run_local(t, 2, cb))
    assert second.success and second.computed == {t.key for t in sweep.tasks if t.pattern == "FFR-RR"}
    fresh = run_sweep(sweep, SweepFolder(tmp_path / "fresh"), lambda t, cb: run_local(t, 1, cb), resume=False)
    w = RankingWeights()
    assert summary_csv(summary_table(second.results, w)[0]) == summary_csv(summary_table(fresh.results, w)[0])


def test_injected_failure_recorded_then_resumed(tiny, tmp_path):
    sweep = define_sweep(tiny, PATTERNS)
    out = tmp_path / "run"
    first = run_sweep(sweep, SweepFolder(out), lambda t, cb: run_local(t, 2, cb, worker=flaky))
    assert [r.message for r in first.failed] == ["injected failure"]
    table, _ = summary_table(first.results, RankingWeights())
    row = table[table["pattern"] == "FFR-RR"].iloc[0]
    assert row["status"] == "failed" and row["message"] == "injected failure"
    second = run_sweep(sweep, SweepFolder(out), lambda t, cb: run_local(t, 2, cb))
    assert second.success and len(second.computed) == 1


def test_cli_sweep_end_to_end_resume_and_failure(tiny_path, tmp_path):
    out = tmp_path / "cli"
    args = [tiny_path, "--patterns", "RRR-RR,FFR-RR", "--grid", "integrator.max_newton_iterations=1,12",
            "--jobs", "2", "--out", out]
    result = _run_cli(*args)
    assert result.exit_code == 1, result.output
    for name in ("summary.csv", "manifest.json", "torque.png", "deflection_heatmap.png", "pareto.png", "ranking.png"):
        assert (out / name).is_file(), name
    lines = (out / "summary.csv").read_text().splitlines()
    assert len(lines) == 5
    header = lines[0].split(",")
    assert header[:4] == ["config", "pattern", "integrator.max_newton_iterations [-]", "status"]
    assert "peak_torque [N m]" in header and "f1_target [Hz]" in header and header[-1] == "message"
    for col in ("residual_vibration_b [m]", "quasi_static_drift_b [m]", "hold_settled [-]",
                "coupler_creep_rate [rad/s]", "r1_tension_rate [N/s]"):
        assert col in header, col
    ok = [dict(zip(header, line.split(","))) for line in lines[1:] if ",ok," in line]
    assert ok and all(row["hold_settled [-]"] in ("0", "1") for row in ok)
    assert sum(",failed," in line for line in lines) == 2  # one Newton iteration cannot converge
    assert "Newton" in result.output and "FFR-RR" in result.output and "configurations" in result.output
    first = (out / "summary.csv").read_bytes()
    again = _run_cli(*args)
    assert again.exit_code == 1 and "2 resumed" in again.output
    assert (out / "summary.csv").read_bytes() == first


def test_cli_bad_path_and_value_exit_2(tiny_path, tmp_path):
    bad = _run_cli(tiny_path, "--set", "links.q.length=1", "--out", tmp_path / "x")
    assert bad.exit_code == 2 and "links.q" in bad.output
    neg = _run_cli(tiny_path, "--grid", "links.a.length=0.2,-1", "--out", tmp_path / "x")
    assert neg.exit_code == 2 and "links.a.length" in neg.output
    both = _run_cli(tiny_path, "--set", "lpm_damping=1e-5", "--grid", "lpm_damping=1e-5,2e-5", "--out", tmp_path / "x")
    assert both.exit_code == 2 and "--set lpm_damping: is also a sweep axis" in both.output
    assert not (tmp_path / "x").exists()


def test_interrupted_sweep_resumes(tiny_path, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "fbl_cli.cli", "sweep", str(tiny_path), "--patterns", "RRR-RR,FRF-RR,FFR-RR,FFF-FF",
           "--jobs", "1", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 60
    while time.time() < deadline and not list(out.glob("configs/*/result.json")):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # kill -9 of the sweep and its workers
    proc.wait()
    done = len(list(out.glob("configs/*/result.json")))
    assert 1 <= done < 4
    result = _run_cli(tiny_path, "--patterns", "RRR-RR,FRF-RR,FFR-RR,FFF-FF", "--jobs", "2", "--out", out)
    assert result.exit_code == 0, result.output
    assert f"{done} resumed" in result.output
    fresh = _run_cli(tiny_path, "--patterns", "RRR-RR,FRF-RR,FFR-RR,FFF-FF", "--jobs", "2", "--out", tmp_path / "f")
    assert (out / "summary.csv").read_bytes() == (tmp_path / "f" / "summary.csv").read_bytes()


def test_dask_local_cluster_equals_local(tiny_path, tmp_path):
    distributed = pytest.importorskip("distributed")
    args = [tiny_path, "--patterns", "RRR-RR,FRF-RR,FFR-RR", "--grid", "r1_spring.damping=1e4,1e5"]
    local = _run_cli(*args, "--jobs", "2", "--out", tmp_path / "local")
    assert local.exit_code == 0, local.output
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        dask = _run_cli(*args, "--executor", "dask", "--scheduler", c.scheduler_address, "--out", tmp_path / "dask")
    assert dask.exit_code == 0, dask.output
    assert (tmp_path / "dask" / "summary.csv").read_bytes() == (tmp_path / "local" / "summary.csv").read_bytes()


# ---------------------------------------------------------------- definitions and their run folders

def test_definition_hash_follows_patterns_grid_and_settings_only(tiny):
    base = define_sweep(tiny, "RRR-RR,FFR-RR", axes=[parse_axis("r1_spring.stiffness=1e6,1e7")])
    same = define_sweep(tiny.model_copy(update={"name": "renamed", "description": "other"}), "ffr-rr,RRR-RR",
                        axes=[parse_axis("r1_spring.stiffness=1000000.0,10000000.0")])
    assert same.hash == base.hash and same.folder_name == base.folder_name == f"sweep-{base.hash[:10]}"
    others = [define_sweep(tiny, "RRR-RR", axes=[parse_axis("r1_spring.stiffness=1e6,1e7")]),
              define_sweep(tiny, "RRR-RR,FFR-RR", axes=[parse_axis("r1_spring.stiffness=1e6,1e8")]),
              define_sweep(tiny, "RRR-RR,FFR-RR", axes=[parse_axis("r1_spring.stiffness=1e6,1e7")],
                           settings=[("links.a.lpm_units", 3)])]
    assert len({base.hash, *(d.hash for d in others)}) == 4
    assert others[2].settings == (("links.a.lpm_units", 3),) and others[2].study.links.a.lpm_units == 3
    assert all(t.study.links.a.lpm_units == 3 for t in others[2].tasks)
    with pytest.raises(SweepError, match=r"--set r1_spring.stiffness: is also a sweep axis"):
        define_sweep(tiny, "RRR-RR", settings=[("r1_spring.stiffness", 1e6)],
                     axes=[parse_axis("r1_spring.stiffness=1e6,1e7")])


def test_interrupted_run_keeps_what_finished_and_resumes(tiny):
    """Orchestration alone (a runner that stores one result, then Ctrl-C): kept count, message, resume."""
    from fbl_cli.sweep.run import MemoryStore, SweepInterrupted
    from fbl_cli.sweep.worker import ConfigurationResult

    sweep = define_sweep(tiny, PATTERNS, settings=[("links.a.lpm_units", 2)])
    store, ran = MemoryStore(), []

    def fake(task):
        ran.append(task.key)
        return ConfigurationResult(task.key, task.order, task.pattern, task.values, task.hash, True, "fake")

    handed = []

    def interrupted(tasks, on_result):
        handed.extend(t.key for t in tasks)
        on_result(fake(tasks[0]))
        on_result(failed_result(tasks[1], "injected failure"))
        raise KeyboardInterrupt

    with pytest.raises(SweepInterrupted) as info:
        run_sweep(sweep, store, interrupted)
    result = info.value.result
    assert result.interrupted and not result.success and result.kept == 1
    assert result.message == "interrupted: 1 of 3 configurations kept (1 failed, run again on resume)"
    messages = {r.key: r.message for r in result.results}
    assert messages[handed[2]] == "not run: the sweep was interrupted"
    ran.clear()
    again = run_sweep(sweep, store, lambda tasks, on_result: [on_result(fake(t)) for t in tasks])
    assert again.success and ran == handed[1:] and again.computed == set(ran)
    frame = again.to_frame()
    assert list(frame["set links.a.lpm_units [-]"]) == [2, 2, 2] and list(frame["status"]) == ["ok"] * 3


def test_each_definition_has_its_own_folder_and_records_its_settings(tiny_path, tmp_path, monkeypatch):
    """A second sweep of the same study leaves the first's summary alone; --set is in summary and manifest;
    the printed list of files is what was written (no plots when nothing succeeded, stale ones removed)."""
    import json

    monkeypatch.chdir(tmp_path)
    first = _run_cli(tiny_path, "--patterns", "RRR-RR", "--jobs", "1")
    assert first.exit_code == 0, first.output
    (folder_a,) = (tmp_path / "results" / "tiny").iterdir()
    summary_a = (folder_a / "summary.csv").read_bytes()
    assert (folder_a / "pareto.png").is_file() and "torque, deflection_heatmap, pareto, ranking" in first.output
    failing = ["--patterns", "RRR-RR", "--set", "integrator.max_newton_iterations=1", "--jobs", "1"]
    second = _run_cli(tiny_path, *failing)
    assert second.exit_code == 1, second.output
    folder_b = next(p for p in (tmp_path / "results" / "tiny").iterdir() if p != folder_a)
    assert (folder_a / "summary.csv").read_bytes() == summary_a
    header, row = ((folder_b / "summary.csv").read_text().splitlines())
    cols = dict(zip(header.split(","), row.split(",")))
    assert cols["set integrator.max_newton_iterations [-]"] == "1" and cols["status"] == "failed"
    manifest = json.loads((folder_b / "manifest.json").read_text())
    assert manifest["definition"]["settings"] == {"integrator.max_newton_iterations": 1}
    assert manifest["definition"]["patterns"] == ["RRR-RR"] and manifest["definition"]["axes"] == {}
    assert folder_b.name == f"sweep-{manifest['definition']['hash'][:10]}"
    written = f"wrote {folder_b.relative_to(tmp_path)}/summary.csv, manifest.json, configs/ (no plots: no configuration"
    assert written in second.output
    assert not list(folder_b.glob("*.png")) and not list(folder_b.glob("*.svg"))
    third = _run_cli(tiny_path, *failing, "--out", folder_a, "--force")  # replace the other definition: figures go
    assert third.exit_code == 1 and not list(folder_a.glob("*.png")) and not list(folder_a.glob("*.svg"))


# ---------------------------------------------------------------- the sweep's processes end with it

def _sweep_process(tiny_path, out, hold: float, *extra, jobs: int = 2):
    """`fbl sweep` of 8 patterns in a session of its own (a terminal's process group), output to files.

    A longer ``hold`` [s] makes each configuration take longer, so the sweep is stopped mid-run.
    """
    cmd = [sys.executable, "-m", "fbl_cli.cli", "sweep", str(tiny_path), "--patterns",
           "RRR-RR,FRF-RR,FFR-RR,FFF-FF,RFR-RR,RRF-RR,FFF-RR,FRR-RR", "--set", f"reference.segments.0.hold={hold}",
           "--jobs", str(jobs), "--out", str(out), *extra]
    err = open(out.parent / f"{out.name}.err", "w")
    # Ctrl-C as a terminal delivers it: the default disposition, whatever this test process had set
    reset = lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)  # noqa: E731
    return (subprocess.Popen(cmd, stdout=err, stderr=err, start_new_session=True, preexec_fn=reset),
            out.parent / f"{out.name}.err")


def _descendants_when_busy(proc, err: Path, workers: int, stored_in: Path | None = None) -> list:
    """Every process below ``proc`` once ``workers`` of them run and the sweep has handed out its
    configurations (its first progress line), then a second more, or until one is stored in ``stored_in``."""
    psutil = pytest.importorskip("psutil")
    seen, deadline, since = {}, time.time() + 60, None
    while time.time() < deadline:
        seen.update({c.pid: c for c in psutil.Process(proc.pid).children(recursive=True)})
        if since is None and len(seen) >= workers and "0/8 configurations" in err.read_text():
            since = time.time()
        if since is not None and (list(stored_in.glob("configs/*/result.json")) if stored_in else
                                  time.time() - since > 1.0):
            return list(seen.values())
        assert proc.poll() is None, "the sweep ended before it could be interrupted"
        time.sleep(0.05)
    raise AssertionError("the sweep did not start its workers")


def _alive(procs) -> list:
    psutil = pytest.importorskip("psutil")
    out = []
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                out.append(p)
        except psutil.NoSuchProcess:
            pass
    return out


def _gone_within(procs, signalled: float, seconds: float) -> float:
    """Seconds from ``signalled`` (time.time()) until none of ``procs`` is alive; fails (and kills them) after ``seconds``."""
    while _alive(procs) and time.time() - signalled < seconds:
        time.sleep(0.05)
    left = _alive(procs)
    for p in left:
        p.kill()
    assert not left, f"alive {seconds} s after the sweep was stopped: {[(p.pid, p.cmdline()[-1:]) for p in left]}"
    return time.time() - signalled


def _kept(out: Path) -> int:
    return sum('"status": "ok"' in p.read_text() for p in out.glob("configs/*/result.json"))


def test_kill_9_of_the_sweep_ends_its_workers_and_helpers(tiny_path, tmp_path):
    """kill -9 of the sweep process alone: its pool workers, forkserver and resource tracker end within seconds."""
    proc, err = _sweep_process(tiny_path, tmp_path / "run", 4.0)
    procs = _descendants_when_busy(proc, err, 4)  # resource tracker, forkserver, 2 workers
    signalled = time.time()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    _gone_within(procs, signalled, 5.0)


def test_kill_9_while_the_figures_are_drawn_ends_every_process(tiny_path, tmp_path):
    """kill -9 of the sweep while its figure processes (forked from it) draw: they end within seconds, and so the
    forkserver and the resource tracker, whose pipes they hold copies of (before: all four stayed for good)."""
    psutil = pytest.importorskip("psutil")
    proc, err = _sweep_process(tiny_path, tmp_path / "run", 0.1)
    me, seen, figures, deadline = psutil.Process(proc.pid), {}, [], time.time() + 60
    while not figures and time.time() < deadline and proc.poll() is None:
        try:
            children = me.children(recursive=True)
            seen.update({c.pid: c for c in children})
            figures = [c for c in children if c.ppid() == proc.pid and c.cmdline() == me.cmdline()]  # forks of it
        except psutil.Error:
            pass
        time.sleep(0.01)
    if not figures:
        pytest.skip("the sweep ended before its figure processes could be seen")
    signalled = time.time()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    _gone_within(list(seen.values()), signalled, 5.0)


def test_ctrl_c_stops_the_sweep_and_says_what_is_kept(tiny_path, tmp_path):
    """Ctrl-C (SIGINT to the terminal's process group): no traceback, the kept count and how to resume, exit 130."""
    out = tmp_path / "run"
    proc, err = _sweep_process(tiny_path, out, 1.0)
    procs = _descendants_when_busy(proc, err, 4, stored_in=out)
    signalled = time.time()
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=20) == 130, err.read_text()[-2000:]
    _gone_within(procs, signalled, 5.0)
    text, kept = err.read_text(), _kept(out)
    assert 1 <= kept < 8
    assert f"interrupted: {kept} of 8 configurations kept in {out}; run the same command again to resume" in text
    assert "Traceback" not in text and "Aborted" not in text


def test_ctrl_c_on_dask_is_quiet_and_ends_the_cluster(tiny_path, tmp_path):
    """Ctrl-C on --executor dask (LocalCluster): no worker tracebacks, the cluster's processes end, exit 130."""
    pytest.importorskip("distributed")
    out = tmp_path / "run"
    proc, err = _sweep_process(tiny_path, out, 4.0, "--executor", "dask", jobs=1)
    procs = _descendants_when_busy(proc, err, 3)  # resource tracker, forkserver, the worker
    signalled = time.time()
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=20) == 130, err.read_text()[-2000:]
    _gone_within(procs, signalled, 10.0)  # the cluster is closed in order: scheduler, workers
    text, kept = err.read_text(), _kept(out)
    assert kept < 8
    assert f"interrupted: {kept} of 8 configurations kept in {out}; run the same command again to resume" in text
    assert "Traceback" not in text and "Aborted" not in text


def test_sweep_control_adds_closed_loop_columns():
    """`--control NAME`: each configuration also runs the controller closed loop; the columns say how
    it behaved, and the configuration's hash (so its stored result) differs from the open-loop one."""
    from fbl_cli.sweep.grid import define_sweep
    from fbl_cli.sweep.worker import CONTROL_COLUMNS, run_configuration
    from fbl_cli.schema.load import load_study

    thesis = load_study("studies/thesis.yaml")
    plain = define_sweep(thesis, ["RRR-RR"])
    closed = define_sweep(thesis, ["RRR-RR"], controller="designed")
    assert closed.tasks[0].controller == "designed" and closed.tasks[0].hash != plain.tasks[0].hash
    assert closed.hash != plain.hash
    result = run_configuration(closed.tasks[0])
    assert result.success, result.message
    m = result.metrics
    assert set(CONTROL_COLUMNS) <= set(m)
    assert m["control_status [-]"] == "ok" and m["control_meets_thesis_targets [-]"] == 1.0
    assert 0.0 < m["control_rise_time [s]"] <= 0.1 and m["control_overshoot [%]"] <= 2.0


def test_sweep_control_names_a_study_controller():
    from fbl_cli.sweep.grid import SweepError, define_sweep
    from fbl_cli.schema.load import load_study

    with pytest.raises(SweepError, match="--control nope"):
        define_sweep(load_study("studies/thesis.yaml"), ["RRR-RR"], controller="nope")


# ---------------------------------------------------------------- sizes and reused folders (issue 12)

def test_grid_size_is_known_and_bounded_before_anything_is_expanded(tiny):
    """A range of 1e12 points is never made: the size comes from the lengths, the refusal states the cost."""
    from fbl_cli.sweep.size import grid_points, size_problem

    huge = parse_axis("r1_spring.stiffness=1e6:1e8:1000000000000")
    assert huge.size == 10 ** 12 and huge.span == (1e6, 1e8, 10 ** 12, "linear")
    axes = [huge, Axis("lpm_damping", (1e-5, 2e-5))]
    assert grid_points(axes, "product") == 2 * 10 ** 12
    with pytest.raises(SweepError, match="zipped axes need equal lengths"):
        grid_points(axes, "zip")
    problem = size_problem(tiny, PATTERNS, axes, "product", jobs=2)
    assert problem.startswith("the sweep has 6,000,000,000,000 configurations (3 patterns x 2,000,000,000,000 grid "
                              "points, axes 1,000,000,000,000 x 2): about ")
    assert "to run on 2 jobs; fbl runs at most 10,000 (--max-configurations N raises the bound)" in problem
    with pytest.raises(SweepError, match="6,000,000,000,000 configurations"):
        define_sweep(tiny, PATTERNS, axes=axes)
    small = [parse_axis("r1_spring.stiffness=1e6:1e8:3")]
    assert size_problem(tiny, PATTERNS, small, "product", maximum=9) is None
    assert "9 configurations" in size_problem(tiny, PATTERNS, small, "product", maximum=8)
    assert len(define_sweep(tiny, PATTERNS, axes=small, max_configurations=9).tasks) == 9


def test_check_grid_applies_the_grid_as_the_sweep_would(tiny):
    from fbl_cli.sweep.size import FULL_CHECK_POINTS, check_grid

    def with_grid(grid, **sweep):
        return tiny.model_copy(update={"sweep": Sweep.model_validate({"patterns": ["RRR-RR"], "grid": grid, **sweep})})

    assert check_grid(with_grid({"links.a.youngs_modulus": [6e10, 7e10]})) == (2, 2)
    with pytest.raises(SweepError, match=r"sweep.grid: links.z: Extra inputs .*\(grid point links.z.mass=1\.0\)"):
        check_grid(with_grid({"links.z.mass": [1.0]}))
    big = {"links.a.youngs_modulus": {"start": 6e10, "stop": 7e10, "num": FULL_CHECK_POINTS + 1},
           "links.b.mass": [0.03, "heavy"]}
    with pytest.raises(SweepError, match=r"links.b.mass: Input should be a valid number.*links.b.mass='heavy'"):
        check_grid(with_grid(big))  # beyond FULL_CHECK_POINTS: each value alone, still every listed one
    with pytest.raises(SweepError, match="sweep: the sweep has 20,000 configurations"):
        check_grid(with_grid({"lpm_damping": {"start": 1e-5, "stop": 2e-5, "num": 20_000}}))


def test_a_folder_of_another_definition_is_told_apart_and_cleared(tiny, tmp_path):
    from fbl_cli.output.sweep_store import clear_sweep, definition_clash, mark_definition

    one, two = define_sweep(tiny, ["RRR-RR"]), define_sweep(tiny, ["RRR-RR", "FFR-RR"])
    out = tmp_path / "run"
    (out / "configs" / "RRR-RR-0123456789ab").mkdir(parents=True)
    assert definition_clash(out, one) is None  # nothing says which definition: any may resume
    mark_definition(out, one)  # as a sweep starts: an interrupted one has no manifest
    assert definition_clash(out, one) is None
    assert definition_clash(out, two).startswith("it holds the sweep of another definition (1 patterns")
    (out / "manifest.json").write_text(json.dumps({"definition": one.describe()}))
    assert definition_clash(out, one) is None
    clash = definition_clash(out, two)
    assert clash.startswith("it holds the sweep of another definition (1 patterns, no grid axes, settings {}; "
                            f"definition {one.hash[:10]}, this one {two.hash[:10]})")
    (out / "manifest.json").write_text("{")
    assert definition_clash(out, one).startswith("its manifest.json is unreadable (")
    for name in ("summary.csv", "pareto.png", "ranking.svg", "notes.txt"):
        (out / name).write_text("x")
    clear_sweep(out)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]  # only what a sweep writes goes


def test_phase_times_recorded_per_configuration_summed_in_the_manifest_and_printed(tiny_path, tmp_path):
    from fbl_cli.sweep.worker import PHASES

    out = tmp_path / "phases"
    result = _run_cli(tiny_path, "--patterns", "RRR-RR,FFR-RR", "--jobs", "1", "--out", out)
    assert result.exit_code == 0, result.output
    docs = [json.loads(p.read_text()) for p in sorted(out.glob("configs/*/result.json"))]
    assert len(docs) == 2
    for doc in docs:
        phases = doc["phase_time [s]"]
        assert set(phases) == set(PHASES) - {"control"}  # every phase that ran (the closed loop did not)
        assert all(v >= 0 for v in phases.values())
        computed = sum(v for k, v in phases.items() if k != "writing")  # the worker's share of its wall time
        assert 0.8 * doc["wall_time [s]"] <= computed <= doc["wall_time [s]"]  # the phases account for it
    manifest = json.loads((out / "manifest.json").read_text())
    for name, total in manifest["phase_time [s]"].items():
        assert total == pytest.approx(sum(d["phase_time [s]"][name] for d in docs), abs=2e-3), name
    means = {k: sum(d["phase_time [s]"][k] for d in docs) / 2 for k in manifest["phase_time [s]"]}
    line = next(s for s in result.output.splitlines() if s.startswith("time per configuration, mean of 2: "))
    assert f"integration {means['integration']:.2g} s" in line and f"writing {means['writing']:.2g} s" in line
    again = _run_cli(tiny_path, "--patterns", "RRR-RR,FFR-RR", "--jobs", "1", "--out", out)  # all resumed
    assert again.exit_code == 0 and json.loads((out / "manifest.json").read_text())["phase_time [s]"] == pytest.approx(
        manifest["phase_time [s]"], abs=2e-3)


def test_geometry_checked_once_per_pattern_and_geometry_same_numbers_as_without(tiny, monkeypatch):
    import math

    from fbl_cli.sweep import worker

    calls = []
    check = worker.geometry_problem
    monkeypatch.setattr(worker, "geometry_problem", lambda *a: calls.append(a[1]) or check(*a))
    monkeypatch.setattr(worker, "_GEOMETRY_CHECKS", {})
    sweep = define_sweep(tiny, "FFR-RR", axes=[Axis("r1_spring.stiffness", (1e6, 1e7, 1e8))])
    cached = [run_configuration(t) for t in sweep.tasks]
    assert calls == ["FFR-RR"]  # one geometry, three stiffnesses: checked once
    fresh = [run_configuration(t, cache=False) for t in sweep.tasks]
    assert len(calls) == 4
    for a, b in zip(cached, fresh):
        assert a.success and b.success and a.metrics.keys() == b.metrics.keys()
        for k, v in a.metrics.items():
            assert v == b.metrics[k] or (math.isnan(v) and math.isnan(b.metrics[k])), k
        assert a.frame.equals(b.frame)
    assert len({t.study.r1_spring.stiffness for t in sweep.tasks}) == 3  # the grid points differ
    # a length is geometry: another key, checked again, and one that cannot close still fails
    bad = define_sweep(tiny, "FFR-RR", axes=[Axis("links.a.length", (0.21345374206, 0.25))])
    results = [run_configuration(t) for t in bad.tasks]
    assert calls[4:] == ["FFR-RR"]  # the study's own length is the geometry checked above; 0.25 is new
    assert results[0].success and not results[1].success and "do not close" in results[1].message


def test_workers_that_write_their_series_store_the_same_files(tiny, tmp_path):
    from fbl_cli.output.sweep_store import SeriesWriter

    sweep = define_sweep(tiny, ["RRR-RR", "FFR-RR"])
    here = run_sweep(sweep, SweepFolder(tmp_path / "here"), lambda t, cb: run_local(t, 1, cb), resume=False)
    there = run_sweep(sweep, SweepFolder(tmp_path / "there"),
                      lambda t, cb: run_local(t, 2, cb, worker=SeriesWriter(tmp_path / "there")), resume=False)
    assert here.success and there.success
    w = RankingWeights()
    assert summary_csv(summary_table(here.results, w)[0]) == summary_csv(summary_table(there.results, w)[0])
    for task in sweep.tasks:
        a, b = tmp_path / "here" / "configs" / task.key, tmp_path / "there" / "configs" / task.key
        assert (a / "timeseries.csv").read_bytes() == (b / "timeseries.csv").read_bytes()
        with np.load(a / "coordinates.npz") as x, np.load(b / "coordinates.npz") as y:
            assert sorted(x.files) == sorted(y.files) and all(np.array_equal(x[k], y[k]) for k in x.files)
        assert "writing" in json.loads((b / "result.json").read_text())["phase_time [s]"]


def test_the_forkserver_preload_loads_every_compiled_function_the_integration_calls():
    """sweep.preload drives the kernel once (a fast-driven crank with both kinds of spring), so the workers
    forked from it inherit the machine code instead of loading numba's cache each."""
    pytest.importorskip("numba")
    from fbl_cli.multibody import kernel
    from fbl_cli.sweep import executors, preload

    assert executors.PRELOAD == ["fbl_cli.sweep.preload"]
    assert preload.warm_kernel() and preload.warm_lowpass()
    from fbl_cli.dynamics import lowpass

    assert lowpass._sosfilt.signatures
    for name in ("residual", "predict", "newton_step", "tangent_values", "refactor", "step_acceleration", "step_rates"):
        assert getattr(kernel, name).signatures, name


def test_a_configuration_stores_its_coordinates_undeflated_and_exact(tiny, tmp_path):
    """coordinates.npz of a sweep configuration holds the run's arrays bit for bit, stored in the archive (not
    deflated: most of a worker's writing time for ~0.64 of the size), and np.load reads it as before."""
    import zipfile

    from fbl_cli.output.sweep_layout import HISTORY_FILE, config_dir
    from fbl_cli.output.sweep_store import write_series_files

    result = run_configuration(define_sweep(tiny, ["FFR-RR"]).tasks[0])
    arrays = result.history.to_arrays()
    write_series_files(tmp_path, result)
    path = config_dir(tmp_path, result.key) / HISTORY_FILE
    with zipfile.ZipFile(path) as archive:
        assert {i.compress_type for i in archive.infolist()} == {zipfile.ZIP_STORED}
    with np.load(path) as back:
        assert sorted(back.files) == sorted(arrays)
        for name, value in arrays.items():
            assert back[name].dtype == np.asarray(value).dtype and np.array_equal(back[name], value), name


def collector_state(task):
    """A worker reporting, as its failed result's message, its collector's state: enabled, objects frozen."""
    import gc

    return failed_result(task, f"{gc.isenabled()} {gc.get_freeze_count()}")


def test_pool_workers_collect_garbage_and_inherit_the_preloaded_heap_frozen(tiny):
    """The forkserver pauses the collector while it preloads and freezes what it loaded: its workers run with
    the collector on (their own objects collected) and the inherited objects frozen (never walked again);
    the preload leaves the collector of a process that imports it as it found it."""
    import gc

    tasks = define_sweep(tiny, ["RRR-RR", "FFR-RR"]).tasks
    seen = []
    run_local(tasks, 2, seen.append, worker=collector_state)
    states = [r.message.split() for r in seen]
    assert len(states) == 2 and all(on == "True" and int(frozen) > 10_000 for on, frozen in states), states
    probe = ("import gc; gc.disable(); import fbl_cli.sweep.preload; off = gc.isenabled(); gc.enable(); "
             "import importlib, fbl_cli.sweep.preload as p; p.load_for_workers(); print(off, gc.isenabled())")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=False)
    assert out.stdout.split() == ["False", "True"], out.stdout + out.stderr
    assert gc.isenabled()


def test_configurations_are_handed_out_longest_first_and_come_back_in_sweep_order(tiny):
    """The runner gets the largest models first (no long configuration left alone at the end); the bodies
    counted per pattern are those of the model built, for the six-bar and a generic study."""
    from fbl_cli.mechanism import build
    from fbl_cli.sweep.run import MemoryStore
    from fbl_cli.sweep.size import configuration_bodies, expected_seconds
    from fbl_cli.sweep.worker import ConfigurationResult

    sweep = define_sweep(tiny, "all", axes=[Axis("integrator.step", (1e-3, 5e-4))])
    handed = []

    def runner(tasks, on_result):
        handed.extend(tasks)
        for t in tasks:
            on_result(ConfigurationResult(t.key, t.order, t.pattern, t.values, t.hash, True, "fake"))

    result = run_sweep(sweep, MemoryStore(), runner)
    costs = [expected_seconds(t) for t in handed]
    assert sorted(t.key for t in handed) == sorted(t.key for t in sweep.tasks) and costs == sorted(costs, reverse=True)
    assert handed[0].pattern == "FFF-FF" and handed[0].values == (("integrator.step", 5e-4),)
    assert [r.key for r in result.results] == [t.key for t in sweep.tasks]
    for pattern in ("RRR-RR", "FRF-RF", "FFF-FF"):
        task = next(t for t in sweep.tasks if t.pattern == pattern)
        assert configuration_bodies(task) == len(build(tiny, pattern).model.bodies), pattern
    generic = load_study(STUDIES / "slider_crank_flexible.yaml")
    for task in define_sweep(generic, "all").tasks:
        assert configuration_bodies(task) == len(build(generic, task.pattern).model.bodies), task.pattern


def test_a_resumed_sweep_loads_none_of_the_model_modules(tiny_path, tmp_path):
    """Every configuration stored ok: the resumed `fbl sweep` neither builds a model (geometry check) nor imports
    the model's modules (multibody, numba, scipy) nor starts the workers' server, and writes the same summary; a
    failed one stored: it does."""
    out = tmp_path / "run"
    first = _run_cli(tiny_path, "--patterns", "RRR-RR,FFR-RR", "--jobs", "1", "--out", out)
    assert first.exit_code == 0, first.output
    probe = ("import sys; from fbl_cli.cli.main import main; sys.argv = ['fbl'] + sys.argv[1:]\n"
             "try:\n    main()\nexcept SystemExit as exc:\n    code = exc.code\n"
             "heavy = sorted(m for m in ('fbl_cli.multibody', 'fbl_cli.mechanism', 'numba', 'scipy', 'matplotlib', "
             "'multiprocessing.forkserver') "
             "if m in sys.modules)\nprint('HEAVY', code, ','.join(heavy))")
    cmd = [sys.executable, "-c", probe, "sweep", str(tiny_path), "--patterns", "RRR-RR,FFR-RR", "--jobs", "1",
           "--out", str(out)]
    before = (out / "summary.csv").read_bytes()
    resumed = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert "HEAVY 0 \n" in resumed.stdout + "\n" and "2 resumed" in resumed.stderr, resumed.stdout + resumed.stderr
    assert (out / "summary.csv").read_bytes() == before
    result = next((out / "configs").glob("FFR-RR-*/result.json"))
    doc = json.loads(result.read_text())
    result.write_text(json.dumps({**doc, "status": "failed", "message": "injected"}))
    again = subprocess.run(cmd, capture_output=True, text=True, check=False)
    # the model is built again here (numba is loaded by whichever process integrates, and the geometry check needs
    # no scipy: neither asserted on)
    heavy = next(line for line in again.stdout.splitlines() if line.startswith("HEAVY"))
    assert heavy.startswith("HEAVY 0 fbl_cli.mechanism,fbl_cli.multibody"), again.stdout + again.stderr
    assert (out / "summary.csv").read_bytes() == before
