"""The closed loop over an uncertain plant (issue 14 item 2): cases drawn from ``control.uncertainty``, each
controller on each case, the fraction that meets the thesis's targets and the worst case.

Cases are every corner of the ranges and/or seeded Monte Carlo draws (case i drawn by its own generator
seeded with (seed, i): the same seed gives the same cases, and more samples keep the first ones). Each case is
a ``control.plant`` perturbation on top of the study's own: the controllers (feedforward, gravity tables, gains,
the PD-LQR design) are built once from the nominal study and the same ones run on every case. The cases run as
tasks on the sweep's executors (``control.tasks``); a store (``output.uncertainty_report.CaseFolder``) keeps each
finished case, so a re-run does only what is missing. Nothing here touches the disk.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
import pandas as pd

from fbl_cli import __version__
from fbl_cli.control.tasks import (
    ControlTask,
    ControlTaskResult,
    remember_setup,
    run_control_task,
)
from fbl_cli.schema import Payload, PlantPerturbation, Study
from fbl_cli.schema.uncertainty import Range, Uncertainty

MAX_CORNERS = 4096  # 2^12: corners of more ranges are refused (Monte Carlo instead)
STATUS_RANK = {"ok": 0, "degraded": 1, "failed": 2, "error": 3}
CASE_COLUMNS = ("rise_time [s]", "settling_time [s]", "overshoot [%]", "peak_applied_torque [N m]")


@dataclass(frozen=True)
class Dimension:
    """One uncertain quantity: its column label and range, and how a drawn number changes the plant."""

    label: str  # uncertainty_cases.csv column, unit in brackets
    range: Range
    kind: str  # field, payload, measurement_delay, torque_constant_factor, encoder_counts
    item: object = None  # the FieldRange or PayloadRange


@dataclass(frozen=True)
class UncertaintyCase:
    """One drawn plant: its key, the drawn value of each dimension (label, value) and the plant it makes."""

    key: str
    values: tuple[tuple[str, float], ...]
    plant: PlantPerturbation


class CaseStore(Protocol):
    """Where finished case runs are kept (``output.uncertainty_report.CaseFolder``)."""

    def load(self, task: ControlTask) -> ControlTaskResult | None: ...

    def save(self, task: ControlTask, result: ControlTaskResult) -> None: ...


def _field_unit(path: str) -> str:
    """The unit of a study field from its schema description ('[Pa]'), or 'value' when it cannot be told."""
    from fbl_cli.schema.base import _Model

    model: object = Study
    info = None
    for part in path.split("."):
        fields = getattr(model, "model_fields", None)
        if not fields or part not in fields:
            return "value"
        info = fields[part]
        kinds = [a for a in (info.annotation, *typing.get_args(info.annotation))
                 if isinstance(a, type) and issubclass(a, _Model)]
        model = kinds[0] if kinds else None
    desc = (info.description or "") if info is not None else ""
    return desc[desc.rfind("[") + 1:-1] if desc.endswith("]") and "[" in desc else "value"


def dimensions(spec: Uncertainty) -> list[Dimension]:
    """The uncertain quantities in a fixed order: fields, payloads, delay, torque constant, encoder counts."""
    out = [Dimension(f"{'+'.join(f.paths)} [{'factor' if f.factor else _field_unit(f.paths[0])}]", f, "field", f)
           for f in spec.fields]
    out += [Dimension(f"payload_{p.link}_at_{p.at:g} [kg]", p.mass, "payload", p) for p in spec.payloads]
    for name, unit in (("measurement_delay", "s"), ("torque_constant_factor", "-"), ("encoder_counts", "-")):
        rng = getattr(spec, name)
        if rng is not None:
            out.append(Dimension(f"{name} [{unit}]", rng, name))
    return out


def draw(rng: Range, gen: np.random.Generator) -> float:
    """One number from the range as its distribution says (a normal truncated to the range by rejection)."""
    lo, hi = rng.low, rng.high
    if hi == lo:
        return lo
    if rng.distribution == "log_uniform":
        return float(math.exp(gen.uniform(math.log(lo), math.log(hi))))
    if rng.distribution == "normal":
        while True:
            x = float(gen.normal(0.5 * (lo + hi), 0.25 * (hi - lo)))
            if lo <= x <= hi:
                return x
    return float(gen.uniform(lo, hi))


def case_plant(base: PlantPerturbation, dims: Sequence[Dimension], numbers: Sequence[float]) -> PlantPerturbation:
    """The plant perturbation of one case: ``base`` (the study's control.plant) with each drawn number applied."""
    fields, payloads, update = dict(base.fields), list(base.payloads), {}
    for d, x in zip(dims, numbers):
        if d.kind == "field":
            for path in d.item.paths:
                fields[path] = f"x{x!r}" if d.item.factor else x
        elif d.kind == "payload":
            if x > 0:
                payloads.append(Payload(link=d.item.link, at=d.item.at, mass=x))
        elif d.kind == "encoder_counts":
            update["encoder_counts"] = round(x)
        else:
            update[d.kind] = x
    return base.model_copy(update={"fields": fields, "payloads": tuple(payloads), **update})


def _case(key: str, base: PlantPerturbation, dims: Sequence[Dimension], numbers: Sequence[float]) -> UncertaintyCase:
    numbers = [round(x) if d.kind == "encoder_counts" else float(x) for d, x in zip(dims, numbers)]
    return UncertaintyCase(key, tuple((d.label, x) for d, x in zip(dims, numbers)), case_plant(base, dims, numbers))


def uncertainty_cases(study: Study) -> list[UncertaintyCase]:
    """The cases of the study's ``control.uncertainty``: corners (``corner-<k>``, low/high of each dimension in
    ``dimensions`` order, the last varying fastest; one end for a range of one value) and/or Monte Carlo draws (``mc-<i>``). ValueError when there are too many corners."""
    spec = study.control.uncertainty
    dims = dimensions(spec)
    base = study.control.plant
    out = []
    if spec.method in ("corners", "both"):
        if 2 ** len(dims) > MAX_CORNERS:
            raise ValueError(f"control.uncertainty.method: {len(dims)} ranges have 2^{len(dims)} corners, more than "
                             f"{MAX_CORNERS}; use monte_carlo")
        ends_of = [(d.range.low, d.range.high) if d.range.high > d.range.low else (d.range.low,) for d in dims]
        for k, ends in enumerate(itertools.product(*ends_of)):  # a range of one value has one end
            out.append(_case(f"corner-{k:04d}", base, dims, ends))
    if spec.method in ("monte_carlo", "both"):
        for i in range(spec.samples):
            gen = np.random.default_rng([spec.seed, i])
            out.append(_case(f"mc-{i:05d}", base, dims, [draw(d.range, gen) for d in dims]))
    return out


def check_uncertainty(study: Study) -> list[UncertaintyCase]:
    """The cases, after checking that every path exists and both ends of every range make a valid plant
    (ValueError naming the field and reason: an unknown path, a factor on a non-positive or non-number field)."""
    from fbl_cli.control.perturb import PlantError, plant_study

    spec = study.control.uncertainty
    if spec is None:
        raise ValueError("control.uncertainty: the study has no uncertainty block (ranges of the plant's "
                         "perturbations) for --uncertainty")
    cases = uncertainty_cases(study)
    dims = dimensions(spec)
    for end in ("low", "high"):
        plant = case_plant(study.control.plant, dims, [getattr(d.range, end) for d in dims])
        try:
            plant_study(study.model_copy(update={"control": study.control.model_copy(update={"plant": plant})}))
        except PlantError as exc:
            raise ValueError(f"control.uncertainty ({end} ends): {str(exc).replace('control.plant.', '')}") from None
    return cases


def task_hash(study: Study, pattern: str, controller: str, plant: PlantPerturbation) -> str:
    """SHA-256 of what one case run depends on (not the study's name or its uncertainty block)."""
    data = study.model_dump(mode="json")
    data.update(name="", description="", sweep=None)
    data["control"]["uncertainty"] = None
    payload = {"fbl": __version__, "study": data, "pattern": pattern, "controller": controller,
               "plant": plant.model_dump(mode="json")}
    return hashlib.sha256(json.dumps(payload, sort_keys=True, allow_nan=True).encode()).hexdigest()


@dataclass
class UncertaintyResult:
    """Every controller on every case; check ``success`` (every case run and judged), ``to_frame()`` (a row per
    case and controller) and ``summary()`` (a row per controller)."""

    pattern: str
    controllers: list[str]
    cases: list[UncertaintyCase]
    runs: dict[tuple[str, str], object] = field(default_factory=dict)  # (case key, controller) -> ControllerRun
    steps: int = 1
    computed: int = 0  # case runs done now (the others were stored)
    cpu_time: float = 0.0  # [s]: the workers' processor time of the case runs done now

    @property
    def success(self) -> bool:
        return all(r.status != "error" for r in self.runs.values())

    @property
    def message(self) -> str:
        errors = sum(r.status == "error" for r in self.runs.values())
        return (f"{len(self.runs)} case runs ({len(self.cases)} cases x {len(self.controllers)} controllers), "
                f"{self.computed} computed now" + (f", {errors} could not be run" if errors else ""))

    def to_frame(self) -> pd.DataFrame:
        """uncertainty_cases: case, controller, the drawn values, status, reason, meets targets, per step rise,
        settling, overshoot and peak applied torque, the run's peak torque and vibration suppression time."""
        rows = []
        for case in self.cases:
            for name in self.controllers:
                run = self.runs[(case.key, name)]
                m = run.metrics
                row = {"case": case.key, "controller": name, **dict(case.values), "status": run.status,
                       "message": run.reason or run.message,
                       "meets_thesis_targets [-]": bool(m.get("meets_thesis_targets [-]", False))}
                for k in range(1, self.steps + 1):
                    for col in CASE_COLUMNS:
                        row[f"step{k}_{col}"] = m.get(f"step{k}_{col}", math.nan)
                for col in ("peak_applied_torque [N m]", "vibration_suppression_time [s]"):
                    row[col] = m.get(col, math.nan)
                rows.append(row)
        return pd.DataFrame(rows)

    def summary(self) -> pd.DataFrame:
        """A row per controller: cases, how many ok, the fraction ok and meeting the targets, the worst case and
        its perturbation (``worst_key``)."""
        table = self.to_frame()
        rows = []
        for name in self.controllers:
            t = table[table["controller"] == name]
            good = (t["status"] == "ok") & t["meets_thesis_targets [-]"].astype(bool)
            worst = t.loc[max(t.index, key=lambda i: worst_key(t.loc[i], self.steps))] if len(t) else None
            rows.append({"controller": name, "cases [-]": len(t), "ok [-]": int((t["status"] == "ok").sum()),
                         "ok_and_meets_targets [-]": int(good.sum()),
                         "fraction_meeting_targets [-]": float(good.mean()) if len(t) else math.nan,
                         "worst_case": None if worst is None else worst["case"],
                         "worst_status": None if worst is None else worst["status"],
                         "worst_message": None if worst is None else worst["message"],
                         "worst_perturbation": None if worst is None else perturbation_text(worst, self.cases)})
        return pd.DataFrame(rows)


def worst_key(row: pd.Series, steps: int) -> tuple:
    """How bad a case run is: its status (error > failed > degraded > ok), missing the targets, then its largest
    ratio of a step's rise, settling or overshoot to the thesis's figure (a missing figure counts as infinite)."""
    from fbl_cli.control.run import THESIS_TARGETS

    ratios = []
    for k in range(1, steps + 1):
        for col in ("rise_time [s]", "settling_time [s]", "overshoot [%]"):
            v = float(row[f"step{k}_{col}"])
            ratios.append(math.inf if math.isnan(v) else max(v, 0.0) / THESIS_TARGETS[col])
    return (STATUS_RANK.get(row["status"], 3), not bool(row["meets_thesis_targets [-]"]), max(ratios, default=0.0))


def perturbation_text(row: pd.Series, cases: Sequence[UncertaintyCase]) -> str:
    """The drawn values of the row's case as 'label = value; ...'."""
    case = next(c for c in cases if c.key == row["case"])
    return "; ".join(f"{label} = {value:.4g}" for label, value in case.values)


def serial_runner(tasks: Sequence[ControlTask], on_result: Callable[[ControlTaskResult], None]) -> None:
    """Run tasks one after another in this process (``--jobs 1``): the same worker function as the pool's."""
    for task in tasks:
        on_result(run_control_task(task))


def run_uncertainty(study: Study, pattern: str | None, store: CaseStore, runner=serial_runner, resume: bool = True,
                    progress: Callable[[int, int], None] | None = None) -> UncertaintyResult:
    """Run the study's ``control.uncertainty``: its controllers (built once on the nominal study) on every case.

    Parameters
    ----------
    study : Study
        A six-bar study with ``control.uncertainty``.
    pattern : str, optional
        Rigid/flexible pattern of the plant (default: the study's).
    store : CaseStore
        Keeps each finished case run (``load``/``save``); a stored run of the same inputs is not run again.
    runner : callable
        ``(tasks, on_result)``: ``sweep.executors.open_runner(.., worker=run_control_task, failed=failed_task)``
        or ``serial_runner``.
    resume : bool
        Take stored case runs (default); False runs every case again.
    progress : callable, optional
        Called with (case runs done, case runs in all) as each finishes.

    Returns
    -------
    UncertaintyResult
        ``to_frame()`` (uncertainty_cases.csv) and ``summary()`` (per controller: fraction meeting the targets,
        worst case).

    Raises
    ------
    ControlError
        No uncertainty block, an unknown path, a range that makes an invalid plant, too many corners.
    """
    from fbl_cli.control.run import ControlError, NominalSetup, check_controllers

    generic = study.links is None  # a generic study: each case's run built in its task (control.tasks)
    pattern = (pattern or study.pattern) if not generic else (study.mechanism.default_pattern() or "generic")
    try:
        cases = check_uncertainty(study)
    except ValueError as exc:
        raise ControlError(str(exc)) from None
    spec = study.control.uncertainty
    names = list(spec.controllers) or [c.name for c in study.control.controllers]
    result = UncertaintyResult(pattern, names, cases, steps=len(study.control.steps))
    tasks = [ControlTask(f"{case.key}-{name}", k * len(names) + j, study, pattern, name, case.plant,
                         series=False, hash=task_hash(study, pattern, name, case.plant))
             for k, case in enumerate(cases) for j, name in enumerate(names)]
    owner = {t.key: (cases[t.order // len(names)].key, t.controller) for t in tasks}
    pending = []
    for task in tasks:
        old = store.load(task) if resume else None
        if old is None:
            pending.append(task)
        else:
            result.runs[owner[task.key]] = old.run
    if pending and generic:
        from fbl_cli.control.generic import generic_problem

        problem = generic_problem(study.model_copy(update={"control": study.control.model_copy(
            update={"uncertainty": None})}), [c for c in study.control.controllers if c.name in names])
        if problem:
            raise ControlError(problem)
    elif pending:  # the nominal plant, tables and each controller built once, here, for every case
        setup = NominalSetup.of(study, pattern)
        check_controllers(study, [c for c in study.control.controllers if c.name in names], setup.plant.built)
        remember_setup(setup)  # the serial runner's worker takes it as built
        built = {}
        for c in study.control.controllers:
            if c.name in names and any(t.controller == c.name for t in pending):
                try:
                    built[c.name] = setup.controller(c)
                except ControlError:
                    raise
                except Exception:  # noqa: BLE001  a design that cannot be made: each case says why (built there)
                    built[c.name] = None
        pending = [replace(t, built=built[t.controller], tables=setup.tables) for t in pending]
    by_key = {t.key: t for t in pending}

    def on_result(res: ControlTaskResult) -> None:
        store.save(by_key[res.key], res)
        result.runs[owner[res.key]] = res.run
        result.computed += 1
        result.cpu_time += res.cpu_time
        if progress is not None:
            progress(len(result.runs), len(tasks))

    runner(pending, on_result)
    return result
