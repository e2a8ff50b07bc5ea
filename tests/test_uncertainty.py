"""The closed loop's uncertainty study (fbl_cli.control.uncertainty, fbl_cli.schema.uncertainty,
fbl_cli.output.uncertainty_report, `fbl control --uncertainty`): the cases drawn, what each case makes of the
plant, bad input, reproducibility, resume and the files written."""

import json
import math

import numpy as np
import pandas as pd
import pytest
import yaml
from click.testing import CliRunner
from small_study import small_study_dict

from fbl_cli.cli.main import main
from fbl_cli.control.perturb import plant_study
from fbl_cli.control.run import run_control
from fbl_cli.control.uncertainty import (
    case_plant,
    dimensions,
    draw,
    run_uncertainty,
    uncertainty_cases,
    worst_key,
)
from fbl_cli.schema import Study
from fbl_cli.schema.uncertainty import Range

E_AB = ["links.a.youngs_modulus", "links.b.youngs_modulus"]


def _data(uncertainty: dict, duration: float = 0.15) -> dict:
    data = small_study_dict()
    data["control"] = {"duration": duration, "steps": [{"at": 0.0, "target": 0.3}],
                       "controllers": [{"name": "designed", "type": "designed"},
                                       {"name": "pd_actuator", "type": "pd"}],
                       "uncertainty": uncertainty}
    return data


def _study(uncertainty: dict, duration: float = 0.15) -> Study:
    return Study.model_validate(_data(uncertainty, duration))


def _write(tmp_path, uncertainty: dict, duration: float = 0.15, name: str = "u.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(_data(uncertainty, duration)), encoding="utf-8")
    return path


THESIS_SET = {"fields": [{"paths": E_AB, "low": 0.7, "high": 1.3, "factor": True},
                         {"paths": ["r1_spring.stiffness"], "low": 1e5, "high": 1e7, "distribution": "log_uniform"}],
              "payloads": [{"link": "b", "at": 0.5, "mass": {"low": 0.0, "high": 0.05}}],
              "measurement_delay": {"low": 0.0, "high": 0.003},
              "torque_constant_factor": {"low": 0.8, "high": 1.2, "distribution": "normal"}}


class MemoryStore:
    def __init__(self):
        self.saved = {}

    def load(self, task):
        old = self.saved.get(task.key)
        return old[1] if old is not None and old[0] == task.hash else None

    def save(self, task, result):
        self.saved[task.key] = (task.hash, result)


# ---------------------------------------------------------------- the cases

def test_same_seed_same_cases_and_more_samples_keep_the_first():
    a = uncertainty_cases(_study({**THESIS_SET, "samples": 5, "seed": 3}))
    b = uncertainty_cases(_study({**THESIS_SET, "samples": 5, "seed": 3}))
    c = uncertainty_cases(_study({**THESIS_SET, "samples": 8, "seed": 3}))
    d = uncertainty_cases(_study({**THESIS_SET, "samples": 5, "seed": 4}))
    assert [x.values for x in a] == [x.values for x in b] == [x.values for x in c[:5]]
    assert [x.values for x in a] != [x.values for x in d]
    assert [x.key for x in a] == [f"mc-{i:05d}" for i in range(5)]


def test_corners_are_every_combination_of_the_ends():
    cases = uncertainty_cases(_study({**THESIS_SET, "method": "corners"}))
    dims = dimensions(_study(THESIS_SET).control.uncertainty)
    assert len(cases) == 2 ** len(dims) == 32
    seen = {tuple(v for _, v in c.values) for c in cases}
    ends = [(d.range.low, d.range.high) for d in dims]
    assert len(seen) == 32 and all(all(v in e for v, e in zip(s, ends)) for s in seen)
    both = uncertainty_cases(_study({**THESIS_SET, "method": "both", "samples": 3}))
    assert len(both) == 35


@pytest.mark.parametrize("distribution, mean, var", [
    ("uniform", 2.0, 4.0 / 12),  # U(1, 3): mean 2, variance (b - a)^2 / 12
    ("log_uniform", 2.0 / math.log(3.0), (9.0 - 1.0) / (2 * math.log(3.0)) - (2.0 / math.log(3.0)) ** 2),
    # log-uniform on [1, 3]: density 1/(x ln 3), mean (b - a)/ln 3, E[x^2] = (b^2 - a^2)/(2 ln 3)
])
def test_draws_follow_their_distribution(distribution, mean, var):
    gen = np.random.default_rng(0)
    x = np.array([draw(Range(low=1.0, high=3.0, distribution=distribution), gen) for _ in range(20000)])
    assert x.min() >= 1.0 and x.max() <= 3.0
    assert abs(x.mean() - mean) < 4 * math.sqrt(var / len(x))  # within 4 standard errors
    assert x.var() == pytest.approx(var, rel=0.05)


def test_normal_is_truncated_to_its_range_at_two_sigma():
    gen = np.random.default_rng(1)
    x = np.array([draw(Range(low=0.8, high=1.2, distribution="normal"), gen) for _ in range(20000)])
    assert x.min() >= 0.8 and x.max() <= 1.2
    assert abs(x.mean() - 1.0) < 0.003
    # a normal truncated at +-2 sigma keeps 95.45 %; its variance is sigma^2 (1 - 2*2*phi(2)/0.9545)
    sigma, phi2 = 0.1, math.exp(-2.0) / math.sqrt(2 * math.pi)
    assert x.var() == pytest.approx(sigma ** 2 * (1 - 4 * phi2 / 0.9545), rel=0.05)


def test_a_case_changes_the_plant_as_control_plant_would():
    study = _study(THESIS_SET)
    dims = dimensions(study.control.uncertainty)
    plant = case_plant(study.control.plant, dims, [0.8, 2e6, 0.03, 0.001, 1.1])
    real = plant_study(study.model_copy(update={"control": study.control.model_copy(update={"plant": plant})}))
    assert real.links.a.youngs_modulus == pytest.approx(0.8 * study.links.a.youngs_modulus, rel=1e-15)
    assert real.links.b.youngs_modulus == pytest.approx(0.8 * study.links.b.youngs_modulus, rel=1e-15)
    assert real.links.c.youngs_modulus == study.links.c.youngs_modulus
    assert real.r1_spring.stiffness == 2e6
    assert [(p.link, p.at, p.mass) for p in plant.payloads] == [("b", 0.5, 0.03)]
    assert plant.measurement_delay == 0.001 and plant.torque_constant_factor == 1.1
    none = case_plant(study.control.plant, dims, [1.0, study.r1_spring.stiffness, 0.0, 0.0, 1.0])
    assert none.payloads == ()  # a zero payload is no payload


def test_worst_case_orders_status_then_targets_then_excess():
    rows = [{"status": "ok", "meets_thesis_targets [-]": True, "step1_rise_time [s]": 0.05,
             "step1_settling_time [s]": 0.1, "step1_overshoot [%]": 0.0},
            {"status": "ok", "meets_thesis_targets [-]": False, "step1_rise_time [s]": 0.05,
             "step1_settling_time [s]": 0.3, "step1_overshoot [%]": 0.0},
            {"status": "ok", "meets_thesis_targets [-]": False, "step1_rise_time [s]": 0.05,
             "step1_settling_time [s]": 0.25, "step1_overshoot [%]": 2.4},
            {"status": "degraded", "meets_thesis_targets [-]": False, "step1_rise_time [s]": 0.05,
             "step1_settling_time [s]": math.nan, "step1_overshoot [%]": 0.0}]
    keys = [worst_key(pd.Series(r), 1) for r in rows]
    assert keys[0] < keys[2] < keys[1] < keys[3]
    assert keys[1][2] == pytest.approx(1.5) and keys[2][2] == pytest.approx(1.25)  # 0.3/0.2; 0.25/0.2 > 2.4/2
    assert keys[3][2] == math.inf  # a step never settled


# ---------------------------------------------------------------- the runs

@pytest.fixture(scope="module")
def nominal_equivalence():
    """A degenerate range (low = high) at the nominal values, and a payload and delay given as ranges of one
    value against the same given to control.plant: the run_control path is the independent reference."""
    unc = {"method": "corners", "controllers": ["designed"],
           "payloads": [{"link": "b", "at": 0.5, "mass": {"low": 0.02, "high": 0.02}}],
           "measurement_delay": {"low": 0.001, "high": 0.001}}
    res = run_uncertainty(_study(unc), None, MemoryStore())
    data = _data({})
    del data["control"]["uncertainty"]
    data["control"]["plant"] = {"payloads": [{"link": "b", "at": 0.5, "mass": 0.02}], "measurement_delay": 0.001}
    return res, run_control(Study.model_validate(data), names=["designed"]).runs[0]


def test_a_case_is_the_same_run_as_control_plant_gives(nominal_equivalence):
    res, ref = nominal_equivalence
    assert len(res.cases) == 1
    run = res.runs[(res.cases[0].key, "designed")]
    assert run.status == ref.status
    for key in ("step1_rise_time [s]", "step1_settling_time [s]", "step1_overshoot [%]",
                "peak_applied_torque [N m]", "vibration_suppression_time [s]"):
        assert run.metrics[key] == ref.metrics[key] or (math.isnan(run.metrics[key]) and math.isnan(ref.metrics[key]))
    t = ref.frame["time [s]"].to_numpy()
    assert run.metrics["step1_peak_applied_torque [N m]"] == float(np.max(np.abs(ref.frame["applied_torque [N m]"]
                                                                                [(t >= 0) & (t <= 0.15)])))


def test_same_seed_same_numbers_and_resume_runs_nothing_again():
    unc = {"samples": 2, "seed": 7, "controllers": ["designed"], **{k: THESIS_SET[k] for k in ("fields",)}}
    study = _study(unc, duration=0.1)
    store = MemoryStore()
    first = run_uncertainty(study, None, store)
    again = run_uncertainty(study, None, MemoryStore())
    pd.testing.assert_frame_equal(first.to_frame(), again.to_frame())
    resumed = run_uncertainty(study, None, store)
    assert first.computed == 2 and resumed.computed == 0
    pd.testing.assert_frame_equal(first.to_frame(), resumed.to_frame())


def test_cli_writes_cases_summary_and_plot_the_same_on_two_jobs_and_dask_and_resumes(tmp_path):
    unc = {"samples": 2, "seed": 2, "controllers": ["designed"], "fields": THESIS_SET["fields"][:1],
           "measurement_delay": {"low": 0.0, "high": 0.002}}
    study = _write(tmp_path, unc, duration=0.1)
    one, two = tmp_path / "one", tmp_path / "two"
    r1 = CliRunner().invoke(main, ["control", str(study), "--uncertainty", "-j", "1", "-o", str(one), "-q"])
    assert r1.exit_code == 0, r1.output
    r2 = CliRunner().invoke(main, ["control", str(study), "--uncertainty", "-j", "2", "-o", str(two), "-q"])
    assert r2.exit_code == 0, r2.output
    for name in ("uncertainty_cases.csv", "uncertainty_summary.csv"):
        assert (one / name).read_bytes() == (two / name).read_bytes(), name
    assert (one / "uncertainty.png").stat().st_size > 10000
    cases = pd.read_csv(one / "uncertainty_cases.csv")
    assert list(cases["case"]) == ["mc-00000", "mc-00001"]
    for col in ("links.a.youngs_modulus+links.b.youngs_modulus [factor]", "measurement_delay [s]", "status",
                "step1_rise_time [s]", "step1_settling_time [s]", "step1_overshoot [%]",
                "step1_peak_applied_torque [N m]"):
        assert col in cases.columns
    summary = pd.read_csv(one / "uncertainty_summary.csv")
    assert summary.loc[0, "cases [-]"] == 2 and summary.loc[0, "worst_case"] in set(cases["case"])
    good = ((cases["status"] == "ok") & cases["meets_thesis_targets [-]"]).mean()
    assert summary.loc[0, "fraction_meeting_targets [-]"] == pytest.approx(good)
    doc = json.loads((one / "uncertainty.json").read_text())
    assert doc["computed_now [-]"] == 2
    pytest.importorskip("distributed")
    dask = tmp_path / "dask"
    r4 = CliRunner().invoke(main, ["control", str(study), "--uncertainty", "--executor", "dask", "-j", "2", "-o",
                                   str(dask), "-q"])
    assert r4.exit_code == 0, r4.output
    assert (dask / "uncertainty_cases.csv").read_bytes() == (one / "uncertainty_cases.csv").read_bytes()
    r3 = CliRunner().invoke(main, ["control", str(study), "--uncertainty", "-j", "1", "-o", str(one), "-q"])
    assert r3.exit_code == 0 and "0 computed now" in r3.output
    assert json.loads((one / "uncertainty.json").read_text())["computed_now [-]"] == 0


# ---------------------------------------------------------------- bad input

@pytest.mark.parametrize("unc, words", [
    ({"fields": [{"paths": E_AB, "low": 1.3, "high": 0.7, "factor": True}]}, "inverts"),
    ({"fields": [{"paths": E_AB, "low": 0.0, "high": 1.3, "factor": True}]}, "factor"),
    ({"torque_constant_factor": {"low": -0.1, "high": 1.2}}, "torque_constant_factor"),
    ({"measurement_delay": {"low": -0.001, "high": 0.002}}, "measurement_delay"),
    ({"measurement_delay": {"low": 0.0, "high": 0.5}}, "not shorter than the run"),
    ({"fields": [{"paths": ["links.b.youngs_modulu"], "low": 0.7, "high": 1.3, "factor": True}]}, "youngs_modulu"),
    ({"fields": [{"paths": ["links.b.youngs_modulus"], "low": -1.0, "high": 1e9}]}, "youngs_modulus"),
    ({"payloads": [{"link": "b", "mass": {"low": -0.01, "high": 0.05}}]}, "payload mass"),
    ({"controllers": ["nope"]}, "nope"),
])
def test_bad_uncertainty_is_one_line_exit_2_nothing_written(tmp_path, unc, words):
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["control", str(_write(tmp_path, unc)), "--uncertainty", "-o", str(out), "-q"])
    assert res.exit_code == 2, res.output
    assert words in res.output and len(res.output.strip().splitlines()) == 1, res.output
    assert not out.exists()


def test_no_uncertainty_block_is_bad_input(tmp_path):
    data = _data({})
    del data["control"]["uncertainty"]
    path = tmp_path / "plain.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    res = CliRunner().invoke(main, ["control", str(path), "--uncertainty", "-o", str(tmp_path / "o"), "-q"])
    assert res.exit_code == 2 and "control.uncertainty" in res.output
    assert not (tmp_path / "o").exists()


def test_a_controller_naming_an_unknown_sensor_is_bad_input(tmp_path):
    data = _data({"controllers": ["x"]})
    data["control"]["controllers"] = [{"name": "x", "type": "pd_lqr", "outputs": ["motor_angle", "nonexistent"]}]
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    res = CliRunner().invoke(main, ["control", str(path), "--uncertainty", "-o", str(tmp_path / "o"), "-q"])
    assert res.exit_code == 2 and "nonexistent" in res.output and len(res.output.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()
