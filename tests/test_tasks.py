"""Closed-loop runs on the sweep's worker pool (fbl_cli.control.tasks, `fbl control --jobs`): the same numbers as
the serial run, and the per-step peak torque of a case run."""

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from small_study import small_study_dict

from fbl_cli.cli.main import main
from fbl_cli.control.tasks import step_peak_torques
from fbl_cli.schema import Step


def test_two_jobs_give_the_serial_run_byte_for_byte(tmp_path):
    data = small_study_dict()
    data["control"] = {"duration": 0.12, "steps": [{"at": 0.0, "target": 0.3}],
                       "controllers": [{"name": "designed", "type": "designed"}, {"name": "pd_actuator", "type": "pd"},
                                       {"name": "pd_coupler", "type": "pd", "feedback": "coupler"}]}
    study = tmp_path / "s.yaml"
    study.write_text(yaml.safe_dump(data), encoding="utf-8")
    outs = {}
    for jobs in ("1", "2"):
        outs[jobs] = tmp_path / f"j{jobs}"
        res = CliRunner().invoke(main, ["control", str(study), "-j", jobs, "-o", str(outs[jobs]), "-q"])
        assert res.exit_code == 0, res.output
    for name in ("control_summary.csv", "designed_timeseries.csv", "pd_actuator_timeseries.csv",
                 "pd_coupler_timeseries.csv", "loop_margins.csv"):  # the margins too: each run's rest comes back
        assert (outs["1"] / name).read_bytes() == (outs["2"] / name).read_bytes(), name


def test_step_peak_torque_is_the_largest_magnitude_in_each_step_window():
    t = np.linspace(0.0, 2.0, 2001)
    u = np.where(t < 1.0, np.sin(2 * np.pi * t), -3.0 * np.sin(np.pi * (t - 1.0)))  # peaks 1 at 0.25 s, 3 at 1.5 s
    out = step_peak_torques(t, u, (Step(at=0.0, target=1.0), Step(at=1.0, target=0.0)), 2.0)
    assert out["step1_peak_applied_torque [N m]"] == pytest.approx(1.0, abs=1e-12)
    assert out["step2_peak_applied_torque [N m]"] == pytest.approx(3.0, abs=1e-12)
    short = step_peak_torques(t[t < 0.5], u[t < 0.5], (Step(at=0.0, target=1.0), Step(at=1.0, target=0.0)), 2.0)
    assert np.isnan(short["step2_peak_applied_torque [N m]"])  # a step the record never reaches
