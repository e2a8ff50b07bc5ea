"""One column name, one formula: every command's metrics on one time series agree on every name they share.

`fbl simulate` (``inverse_metrics``), the sweep's summary (``configuration_metrics``) and `fbl control`
(``run_metrics``) each report metrics by column name. Run all three on the same time series -- a
driven run of the small study, with the closed loop's columns added (the applied torque being the
output torque with the rotor, a different quantity from the driving torque) -- and any column name
computed two ways shows up as two values.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from small_study import small_study_dict

from fbl_cli.control.plant import pose_tables
from fbl_cli.control.run import run_metrics
from fbl_cli.dynamics.inverse import column_values, run_inverse_dynamics
from fbl_cli.dynamics.motor_sizing import size_motor_run
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import Study
from fbl_cli.sweep.worker import configuration_metrics

PATTERN = "FFR-RR"  # a, b flexible: per-link deflection columns in all three


@pytest.fixture(scope="module")
def three_ways():
    data = small_study_dict()
    data["control"] = {"steps": [{"at": 0.0, "target": 0.3}], "duration": 0.15}
    study = Study.model_validate(data)
    ref = Reference.from_schema(study.reference)
    res = run_inverse_dynamics(study, PATTERN, reference=ref)
    assert res.success, res.message
    frame = res.frame.copy()
    # the closed loop's own columns: the torque the motor applies at the output (rotor included)
    applied = size_motor_run(frame, study.motor, ref).output_torque
    frame["applied_torque [N m]"] = applied
    frame["saturated_command [-]"] = applied
    limit = study.motor.output_torque_limit()
    sweep = configuration_metrics(res.frame, study, PATTERN, ref, res.metrics, res.frequencies)
    control = run_metrics(frame, study, PATTERN, pose_tables(study), limit)
    return {"inverse": res.metrics, "sweep": sweep, "control": control}, frame


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def test_every_shared_column_has_one_value(three_ways):
    metrics, _ = three_ways
    names = list(metrics)
    compared = 0
    for i, first in enumerate(names):
        for second in names[i + 1:]:
            for key in sorted(set(metrics[first]) & set(metrics[second])):
                assert _same(metrics[first][key], metrics[second][key]), \
                    f"{key}: {first} {metrics[first][key]!r} != {second} {metrics[second][key]!r}"
                compared += 1
    assert compared >= 20  # the runs do share columns (names not silently diverged apart)
    for link in ("a", "b"):  # the deflection size, which all three report
        assert all(f"rms_deflection_{link} [m]" in m for m in metrics.values())


def test_control_reports_the_applied_torque_under_its_own_name(three_ways):
    """The closed loop's torque includes the rotor: not the driving torque that peak_torque names."""
    metrics, frame = three_ways
    control = metrics["control"]
    assert "peak_torque [N m]" not in control and "rms_torque [N m]" not in control
    applied = frame["applied_torque [N m]"].to_numpy()
    assert control["peak_applied_torque [N m]"] == pytest.approx(np.max(np.abs(applied)), rel=1e-12)
    assert control["peak_applied_torque [N m]"] > metrics["inverse"]["peak_torque [N m]"]


def test_rms_deflection_is_the_worst_nodes_time_weighted_rms(three_ways):
    """Independently of the metrics module: per node the trapezoidal mean square over the run, then the worst."""
    metrics, frame = three_ways
    t = column_values(frame, "time")
    for link in ("a", "b"):
        cols = [c for c in frame.columns if c.startswith(f"{link}_deflection_")]
        d = frame[cols].to_numpy(float)
        mean_square = (0.5 * (d[1:] ** 2 + d[:-1] ** 2) * np.diff(t)[:, None]).sum(axis=0) / (t[-1] - t[0])
        expected = float(np.sqrt(mean_square.max()))
        for m in metrics.values():
            assert m[f"rms_deflection_{link} [m]"] == pytest.approx(expected, rel=1e-12)
