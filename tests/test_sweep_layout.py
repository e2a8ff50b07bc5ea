"""output.sweep_layout: what `fbl sweep` can tell about a run folder before it reads the study."""

from __future__ import annotations

from fbl_cli.output.sweep_layout import all_stored, config_dir, nothing_stored


def test_nothing_stored_is_said_only_where_no_configuration_can_be(tmp_path):
    out = tmp_path / "run"
    assert nothing_stored(out)  # no folder yet
    out.mkdir()
    (out / "summary.csv").write_text("")
    assert nothing_stored(out)  # a folder without configs/
    config_dir(out, "FFR-RR-abc").mkdir(parents=True)
    assert not nothing_stored(out) and not all_stored(out, ["FFR-RR-abc"])  # configs/ begun, this one not finished
    (config_dir(out, "FFR-RR-abc") / "result.json").write_text("{}")
    assert all_stored(out, ["FFR-RR-abc"])
    results = tmp_path / "results"
    assert nothing_stored(None, results)  # the default folders: results/<study>/sweep-<hash>
    (results / "thesis" / "FFR-RR" / "simulate").mkdir(parents=True)
    assert nothing_stored(None, results)  # a simulation is not a sweep
    (results / "thesis" / "sweep-0123456789" / "configs").mkdir(parents=True)
    assert not nothing_stored(None, results)  # some sweep's configurations may be this one's
