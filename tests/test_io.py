"""Study loading (duplicate keys, YAML error lines) and the output-folder check of ``fbl_cli.schema.load`` and ``fbl_cli.output.files``."""

from __future__ import annotations

import errno
import os
from collections import namedtuple
from pathlib import Path

import pytest
import yaml

from fbl_cli.schema import load
from fbl_cli.output import files as fio
from fbl_cli.schema.load import StudyError, load_study
from fbl_cli.output.files import output_folder_problem

ROOT = Path(__file__).resolve().parents[1]
THESIS = ROOT / "studies" / "thesis.yaml"


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "study.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def _thesis_lines() -> list[str]:
    return THESIS.read_text(encoding="utf-8").splitlines()


def _line_of(lines: list[str], start: str) -> int:
    """1-based number of the first line starting with ``start``."""
    return next(k for k, line in enumerate(lines, 1) if line.startswith(start))


# ---------------------------------------------------------------------------------- duplicate keys


def test_duplicate_top_level_key_refused_with_both_lines(tmp_path):
    lines = _thesis_lines()
    first = _line_of(lines, "pattern:")
    lines.insert(first, "pattern: RRR-RR")  # PyYAML alone would silently run RRR-RR
    path = _write(tmp_path, "\n".join(lines) + "\n")
    with pytest.raises(StudyError) as info:
        load_study(path)
    assert str(info.value) == (f"{path}: line {first + 1}: duplicate key 'pattern' (first given at line {first})")


@pytest.mark.parametrize("text, message", [
    ("name: x\nreference:\n  start: 0.0\n  start: 0.1\n", r"line 4: duplicate key 'start' \(first given at line 3\)"),
    ("name: x\ngravity: {a: 1, a: 2}\n", r"line 2: duplicate key 'a'"),  # in a flow mapping
    ("name: 'thesis\ndescription: x\npattern: FFR-RR\n", r": line 1: the quoted scalar that starts here is not closed"),
    ("name: x\nreference:\n  start: 0.0\n segments: []\n",
     r": line 4: .*check the indentation; in the block mapping that starts at line 1"),
])
def test_yaml_errors_name_their_line(tmp_path, text, message):
    """Nested and flow-mapping duplicate keys, an unclosed quote, a misindented line: the right line named."""
    with pytest.raises(StudyError, match=message):
        load_study(_write(tmp_path, text))


def test_merge_key_may_still_be_overridden():
    """``<<: *anchor`` then one of its keys is YAML's override, not a duplicate."""
    data = yaml.load("base: &b {x: 1, y: 2}\nother:\n  <<: *b\n  y: 3\n", Loader=load._StudyLoader)
    assert data["other"] == {"x": 1, "y": 3}


def test_equal_keys_in_different_mappings_are_fine():
    data = yaml.load("a: {k: 1}\nb: {k: 2}\n", Loader=load._StudyLoader)
    assert data == {"a": {"k": 1}, "b": {"k": 2}}


# --------------------------------------------------------------------------------- YAML error lines


def test_unclosed_bracket_names_the_line_it_opens_on(tmp_path):
    """PyYAML finds the missing ']' lines later; the message names the '[' line (gravity's, here)."""
    lines = _thesis_lines()
    k = _line_of(lines, "gravity: [")
    lines[k - 1] = lines[k - 1].replace("]", "")
    path = _write(tmp_path, "\n".join(lines) + "\n")
    with pytest.raises(StudyError) as info:
        load_study(path)
    message = str(info.value)
    assert message.startswith(f"{path}: line {k}: the flow sequence that starts here is not closed"), message
    assert "\n" not in message




def test_tab_names_its_line(tmp_path):
    with pytest.raises(StudyError, match=r": line 2: .*'\\t'"):
        load_study(_write(tmp_path, "name: x\n\tpattern: FFR-RR\n"))


def test_non_finite_yaml_numbers_refused_by_the_schema(tmp_path):
    text = THESIS.read_text(encoding="utf-8").replace("stiffness: 1.0e7", "stiffness: .inf")
    with pytest.raises(StudyError, match=r"r1_spring\.stiffness: must be a finite number; got inf$"):
        load_study(_write(tmp_path, text))


# ------------------------------------------------------------------------------- output folder check


def test_output_folder_fine_when_new_or_existing(tmp_path):
    assert output_folder_problem(tmp_path / "new" / "deeper") is None
    assert output_folder_problem(tmp_path) is None
    assert list(tmp_path.iterdir()) == []  # the probe file is gone


def test_output_folder_is_a_file_or_under_a_file(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert output_folder_problem(afile) == "is a file, not a folder"
    assert output_folder_problem(afile / "sub") == f"{afile} is a file, not a folder"


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root writes into read-only folders")
def test_output_folder_read_only(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        assert output_folder_problem(ro / "out") == f"cannot write in {ro}: Permission denied"
    finally:
        ro.chmod(0o755)


def test_output_folder_refusing_files(tmp_path, monkeypatch):
    """Whoever runs the test (root ignores permissions): a folder that refuses a new file is named."""
    def refuse(**kwargs):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))
    monkeypatch.setattr(fio.tempfile, "mkstemp", refuse)
    assert output_folder_problem(tmp_path / "out") == f"cannot write in {tmp_path}: Permission denied"


def test_output_folder_on_a_full_disk(tmp_path, monkeypatch):
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(fio.shutil, "disk_usage", lambda path: usage(1e9, 1e9 - 2e5, 2e5))
    problem = output_folder_problem(tmp_path / "out")
    assert problem == f"only 0.2 MB free on the disk of {tmp_path}; fbl needs 16 MB to write its results"


# ------------------------------------------------------------------------- all-or-nothing results


def test_staged_results_are_published_together(tmp_path):
    out = tmp_path / "a" / "b"
    stage = fio.stage_folder(out)
    (stage / "one.csv").write_text("1\n")
    (stage / "two.json").write_text("{}\n")
    assert sorted(p.name for p in out.iterdir()) == [stage.name]  # nothing visible in out yet
    fio.publish(stage)
    assert sorted(p.name for p in out.iterdir()) == ["one.csv", "two.json"]
    assert fio.discard_staged() is None


def test_discarded_results_leave_the_folder_as_it_was(tmp_path):
    """A failed run: its staging folder and the folders made for it go; an earlier run's files stay."""
    old = tmp_path / "old"
    old.mkdir()
    (old / "timeseries.csv").write_text("old\n")
    stage = fio.stage_folder(old)
    (stage / "timeseries.csv").write_text("new, half written")
    new = tmp_path / "x" / "y"
    fio.stage_folder(new)
    assert fio.discard_staged() == old
    assert [p.name for p in old.iterdir()] == ["timeseries.csv"] and (old / "timeseries.csv").read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old"]  # x/y, made for the failed run, removed


# ---------------------------------------------------------------------------------- sizes of a study file


def _alias_bomb(levels: int = 9) -> str:
    """The thesis study with a sweep grid whose axes nest aliases: 9 lines that expand to 9**9 values."""
    paths = ["links.a.mass", "links.b.mass", "links.c.mass", "links.r.mass", "links.r1.mass", "links.a.length",
             "links.b.length", "links.c.length", "links.r.length"]
    lines = ["sweep:", "  patterns: [FFR-RR]", "  grid:", f"    {paths[0]}: &l0 [{', '.join(['1'] * 9)}]"]
    for k in range(1, levels):
        lines.append(f"    {paths[k]}: &l{k} [{', '.join([f'*l{k - 1}'] * 9)}]")
    return THESIS.read_text(encoding="utf-8") + "\n" + "\n".join(lines) + "\n"


def test_alias_bomb_refused_before_it_is_built(tmp_path):
    path = _write(tmp_path, _alias_bomb())
    with pytest.raises(StudyError, match=r"holds 4\.\de\+08 values once its aliases \(\*name\) are expanded; a study has at most 200,000"):
        load_study(path)


def test_aliases_that_stay_small_are_fine(tmp_path):
    study = load_study(_write(tmp_path, _alias_bomb(levels=3)))  # 9**3 values: refused by the grid, not the loader
    assert len(study.sweep.grid["links.a.mass"]) == 9


def test_study_file_size_bounded(tmp_path):
    path = _write(tmp_path, THESIS.read_text(encoding="utf-8") + "#" * 1_000_001 + "\n")
    with pytest.raises(StudyError, match=r"larger than 1 MB; a study file is a few kB"):
        load_study(path)


def test_a_folder_is_not_a_study(tmp_path):
    with pytest.raises(StudyError, match="is a folder, not a study file"):
        load_study(tmp_path)


# ---------------------------------------------------------------------------------- writes stay inside their folder


def test_a_write_outside_the_output_folder_is_refused(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    with fio.writing_into(out):
        fio.atomic_write_text(out / "inside.csv", "ok\n")
        for escape in (out / ".." / "escaped.csv", tmp_path / "escaped.csv", Path("/tmp") / "fbl-escaped.csv"):
            with pytest.raises(fio.OutsideOutput, match="outside the output folder"):
                fio.atomic_write_text(escape, "no\n")
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["inside.csv", "out"]
    assert not Path("/tmp/fbl-escaped.csv").exists()
    fio.atomic_write_text(tmp_path / "anywhere.csv", "fine\n")  # no run active: `fbl report --out` writes anywhere


def test_a_staged_write_named_outside_the_stage_is_refused(tmp_path):
    """A name that slipped past the schema (a controller '../../escaped') cannot leave the staged folder."""
    import pandas as pd

    from fbl_cli.control.run import ControllerRun, ControlResult
    from fbl_cli.output.control_report import write_control

    out = tmp_path / "out" / "x"
    stage = fio.stage_folder(out)
    frame = pd.DataFrame({"time [s]": [0.0, 1.0]})
    result = ControlResult("FFR-RR", 9.45, "output", [ControllerRun("../../escaped", "pd", True, "", frame)])
    with pytest.raises(fio.OutsideOutput, match=r"escaped_timeseries\.csv: resolves to .*outside the output folder"):
        write_control(result, stage, [])
    assert fio.discard_staged() == out
    assert sorted(p.name for p in tmp_path.rglob("*")) == []


# ---------------------------------------------------------------------------------- a run folder's lock


def test_the_lock_refuses_a_second_run_naming_the_first_and_goes_with_it(tmp_path):
    folder = tmp_path / "a" / "run"
    with fio.run_lock(folder, "fbl sweep study.yaml"):
        assert (folder / fio.LOCK_FILE).read_text() == f"{os.getpid()}\nfbl sweep study.yaml\n"
        with pytest.raises(fio.FolderBusy, match=rf"another fbl run is writing into this folder \(pid {os.getpid()}: "
                                                 r"fbl sweep study\.yaml\); wait for it to end, or write elsewhere"):
            with fio.run_lock(folder, "fbl sweep other.yaml"):
                pass
        assert (folder / fio.LOCK_FILE).is_file()  # the refused run leaves the holder's lock alone
    assert not (tmp_path / "a").exists()  # made for the run, left empty: removed
    with fio.run_lock(folder):  # free again
        (folder / "result.csv").write_text("1\n")
    assert [p.name for p in folder.iterdir()] == ["result.csv"]


def test_the_lock_is_released_when_its_holder_is_killed(tmp_path):
    """flock: the kernel drops the lock with the process, so a killed run never blocks the folder."""
    import subprocess
    import sys

    folder = tmp_path / "run"
    code = ("import sys, time; from fbl_cli.output.files import run_lock\n"
            f"with run_lock({str(folder)!r}, 'holder'):\n    print('held', flush=True); time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(fio.FolderBusy, match=f"pid {proc.pid}: holder"):
            with fio.run_lock(folder):
                pass
    finally:
        proc.kill()
        proc.wait()
    with fio.run_lock(folder):  # the stale lock file is there, but nobody holds it
        pass


def test_numeric_csv_text_is_the_text_pandas_writes():
    """The row-by-row CSV of a time series, byte for byte pandas' to_csv with the same float format: extremes,
    negative zero, integers, headers that need quoting; anything else (nan, text, booleans) is left to pandas."""
    import numpy as np
    import pandas as pd

    from fbl_cli.output.files import CSV_FLOAT, numeric_csv_text

    rng = np.random.default_rng(3)
    frame = pd.DataFrame({"time [s]": np.linspace(0.0, 2.0, 501), "tiny [m]": 1e-300 * rng.standard_normal(501),
                          "huge [N]": 1e300 * rng.standard_normal(501), 'a "quoted", name': -0.0,
                          "count [-]": np.arange(501), "rounded": np.round(rng.standard_normal(501), 3),
                          "Δ unicode [rad]": rng.standard_normal(501) * 10.0 ** rng.integers(-20, 20, 501)})
    assert numeric_csv_text(frame) == frame.to_csv(index=False, float_format=CSV_FLOAT)
    for other in (frame.assign(gap=np.where(np.arange(501) % 7, 1.0, np.nan)), frame.assign(kind="x"),
                  frame.assign(flag=True), pd.DataFrame()):
        assert numeric_csv_text(other) is None


def test_numeric_csv_text_compiled_is_the_text_pandas_writes(monkeypatch):
    """An all-float time series in a process with numba loaded (a command that integrates) goes through the
    compiled formatter (``csv_format.numbers_csv``): byte for byte pandas' to_csv, extremes, negative zero,
    values at 10-digit ties and headers that need quoting included; with numba not loaded the rows are formatted
    by Python: the same text."""
    import sys

    import numba  # noqa: F401 - loaded, as after an integration
    import numpy as np
    import pandas as pd

    from fbl_cli.output import csv_format
    from fbl_cli.output.files import CSV_FLOAT, numeric_csv_text

    rng = np.random.default_rng(4)
    frame = pd.DataFrame({"time [s]": np.linspace(0.0, 2.0, 701), "tiny [m]": 1e-300 * rng.standard_normal(701),
                          "huge [N]": 1e300 * rng.standard_normal(701), 'a "quoted", name': -0.0,
                          "ties [-]": np.arange(701) * 0.5 + 1.00000000005,
                          "Δ unicode [rad]": rng.standard_normal(701) * 10.0 ** rng.integers(-20, 20, 701)})
    calls = []
    pandas_text = frame.to_csv(index=False, float_format=CSV_FLOAT)
    original = csv_format.numbers_csv
    monkeypatch.setattr(csv_format, "numbers_csv", lambda v: calls.append(v.shape) or original(v))
    assert numeric_csv_text(frame) == pandas_text
    assert calls == [(701, 6)]
    monkeypatch.delitem(sys.modules, "numba")
    assert numeric_csv_text(frame) == pandas_text
    assert calls == [(701, 6)]  # not called again: Python formatted the rows


def test_libyaml_parses_every_study_as_the_python_parser_does(tmp_path):
    """Studies are parsed by libyaml where PyYAML has it (~5x faster), built by the same Python constructor: every
    study file of the repository gives the same data, types included, as PyYAML's Python parser; a document libyaml
    refuses (a duplicate key, a bracket left open) is reported in the Python parser's words, line included."""
    import re
    from pathlib import Path

    from fbl_cli.schema import load

    if load._FastStudyLoader is None:
        pytest.skip("PyYAML without libyaml: the Python parser alone")
    files = sorted(Path("studies").glob("*.yaml"))
    assert len(files) >= 10
    for path in files:
        text = path.read_text()
        fast, python = (yaml.load(text, Loader=loader) for loader in (load._FastStudyLoader, load._StudyLoader))
        assert fast == python and repr(fast) == repr(python), path
    for bad, said in (("name: a\nname: b\n", "duplicate key 'name' (first given at line 1)"),
                      ("name: [a, b\npattern: FFR-RR\n", "line 1: the flow sequence that starts here is not closed")):
        with pytest.raises(yaml.YAMLError):
            yaml.load(bad, Loader=load._FastStudyLoader)
        study = tmp_path / "bad.yaml"
        study.write_text(bad)
        with pytest.raises(load.StudyError, match=re.escape(said)):
            load.load_study(study)


@pytest.mark.parametrize("text", ["name: a\npattern:\tFFR-RR\n", "name: a # c\npattern: FFR-RR\t# the pattern\n",
                                  "name: a\nlinks: {a:\t{length: 0.1}}\n"])
def test_a_tab_libyaml_takes_as_a_separator_is_refused_as_without_libyaml(tmp_path, text):
    """libyaml takes a tab after ``key:`` or before a comment as a separator, PyYAML's Python parser refuses it
    ("found character '\\t' that cannot start any token"): a study must be refused alike with or without libyaml
    installed (the Python parser's verdict and words, its line), not valid on one machine and not on another."""
    from fbl_cli.schema import load

    study = tmp_path / "tab.yaml"
    study.write_text(text)
    with pytest.raises(yaml.YAMLError):
        yaml.load(text, Loader=load._StudyLoader)
    with pytest.raises(load.StudyError, match=r"tab\.yaml: line \d: .*found character '\\t' that cannot start any token"):
        load.load_study(study)


@pytest.mark.parametrize("text, said", [("name: 2001-13-45\n", "month must be in 1..12"),
                                        ("name: a\npattern: !!float abc\n", "could not convert string to float")])
def test_a_value_the_yaml_constructor_cannot_build_is_bad_input_naming_the_file(tmp_path, text, said):
    """A scalar YAML resolves to a timestamp that is no date, or an explicit tag its text does not fit: the
    constructor raises ValueError (with libyaml or without), which escaped as an unexpected failure (exit 1);
    it is the study's fault: StudyError naming the file, the line and the reason."""
    import re

    from fbl_cli.schema import load

    study = tmp_path / "value.yaml"
    study.write_text(text)
    with pytest.raises(load.StudyError, match=rf"value\.yaml: line \d: .*{re.escape(said)}"):
        load.load_study(study)
