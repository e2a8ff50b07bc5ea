"""Files of `fbl control --uncertainty`: each finished case run (resume), uncertainty_cases.csv,
uncertainty_summary.csv, uncertainty.json and the uncertainty.png figure.

Folder layout::

    cases/<case>-<controller>.json   one case run: hash of its inputs, status, reason, metrics (its presence
                                     with the same hash marks it done: a re-run skips it)
    uncertainty_cases.csv            a row per case and controller: drawn values, status, per-step figures
    uncertainty_summary.csv          a row per controller: fraction ok and meeting the targets, the worst case
    uncertainty.json                 the uncertainty block, counts, provenance
    uncertainty.png                  rise, settling, overshoot and peak torque over the cases
"""

from __future__ import annotations

import json
from pathlib import Path

from fbl_cli.control.run import THESIS_TARGETS, ControllerRun
from fbl_cli.control.tasks import ControlTask, ControlTaskResult
from fbl_cli.control.uncertainty import UncertaintyResult
from fbl_cli.output.files import atomic_write_text, save_figure, write_csv, write_json

CASES_DIR = "cases"


_SKIP = object()


def _plain(value):
    """A metric as the case file keeps it: text, bool or a float (nan and inf as Python's json writes them, read
    back the same); _SKIP for arrays and the like."""
    value = value.item() if hasattr(value, "item") and getattr(value, "ndim", 0) == 0 else value
    if isinstance(value, (str, bool)):
        return value
    if isinstance(value, (int, float)):
        return float(value)
    return _SKIP


class CaseFolder:
    """A run folder as the uncertainty's case store (``control.uncertainty.CaseStore``)."""

    def __init__(self, out: Path) -> None:
        self.out = Path(out)

    def path(self, task: ControlTask) -> Path:
        return self.out / CASES_DIR / f"{task.key}.json"

    def load(self, task: ControlTask) -> ControlTaskResult | None:
        """The stored run of ``task`` if present, readable and computed from the same inputs (hash)."""
        try:
            doc = json.loads(self.path(task).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        if doc.get("hash") != task.hash:
            return None
        metrics = dict(doc.get("metrics", {}))
        run = ControllerRun(task.controller, str(doc.get("type", "")), bool(doc.get("success")),
                            str(doc.get("message", "")), metrics=metrics, wall_time=float(doc.get("wall_time", 0.0)),
                            status=str(doc.get("status", "error")), reason=str(doc.get("reason", "")))
        return ControlTaskResult(task.key, task.order, run)

    def save(self, task: ControlTask, result: ControlTaskResult) -> None:
        """Store one case run atomically (its file appears whole or not at all)."""
        run = result.run
        (self.out / CASES_DIR).mkdir(parents=True, exist_ok=True)
        doc = {"key": task.key, "hash": task.hash, "controller": run.name, "type": run.kind, "success": run.success,
               "message": run.message, "status": run.status, "reason": run.reason, "wall_time": run.wall_time,
               "metrics": {k: _plain(v) for k, v in run.metrics.items() if _plain(v) is not _SKIP}}
        atomic_write_text(self.path(task), json.dumps(doc, indent=1, sort_keys=True) + "\n")


PANELS = (("rise_time [s]", "rise time [s]"), ("settling_time [s]", "settling time [s]"),
          ("overshoot [%]", "overshoot [%]"), ("peak_applied_torque [N m]", "peak applied torque [N m]"))


def plot_uncertainty(result: UncertaintyResult, torque_limit: float):
    """Rise, settling, overshoot and peak applied torque of every step over the cases, a marker per case run
    (hollow: not ok or missing the targets), the thesis's figure (and the torque limit) dashed."""
    import matplotlib.pyplot as plt

    from fbl_cli.output.glyphs import drawable

    table = result.to_frame()
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True, layout="constrained")
    targets = {**THESIS_TARGETS, "peak_applied_torque [N m]": torque_limit}
    case_index = {c.key: i for i, c in enumerate(result.cases)}
    markers = "os^Dv<>"
    for ax, (col, label) in zip(axes.flat, PANELS):
        for j, name in enumerate(result.controllers):
            t = table[table["controller"] == name]
            x = t["case"].map(case_index).to_numpy(float)
            good = ((t["status"] == "ok") & t["meets_thesis_targets [-]"].astype(bool)).to_numpy()
            for k in range(1, result.steps + 1):
                y = t[f"step{k}_{col}"].to_numpy(float)
                color = f"C{(j * result.steps + k - 1) % 10}"
                m = markers[(k - 1) % len(markers)]
                ax.plot(x[good], y[good], m, ms=3.5, color=color, ls="none", label=drawable(f"{name} step {k}"))
                ax.plot(x[~good], y[~good], m, ms=4.5, mfc="none", color=color, ls="none")
        ax.axhline(targets[col], color="k", ls="--", lw=0.8)
        ax.set_ylabel(drawable(label))
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("case")
    axes[0, 0].legend(fontsize=7, loc="best")
    fig.suptitle(drawable(f"{result.pattern}: {len(result.cases)} cases; filled: ok and within the thesis's "
                          "targets, hollow: not; dashed: the thesis's figure (torque: the limit)"), fontsize=9)
    return fig


def write_uncertainty(result: UncertaintyResult, out: Path, spec: dict, torque_limit: float,
                      origin: dict | None = None, svg: bool = False) -> list[str]:
    """The tables, uncertainty.json and the figure into ``out`` (the case files are already there); returns the
    names written."""
    write_csv(result.to_frame(), out / "uncertainty_cases.csv")
    summary = result.summary()
    write_csv(summary, out / "uncertainty_summary.csv")
    write_json({"pattern": result.pattern, "uncertainty": spec, "cases [-]": len(result.cases),
                "controllers": result.controllers, "computed_now [-]": result.computed,
                "summary": json.loads(summary.to_json(orient="records")), **(origin or {})},
               out / "uncertainty.json")
    save_figure(plot_uncertainty(result, torque_limit), out / "uncertainty", svg)
    return ["uncertainty_cases.csv", "uncertainty_summary.csv", "uncertainty.json",
            "uncertainty.png" + ("/svg" if svg else ""), f"{CASES_DIR}/"]


def summary_text(result: UncertaintyResult) -> str:
    """Per controller: how many cases are ok and meet the thesis's targets, and the worst case with its
    perturbation."""
    lines = []
    for row in result.summary().to_dict("records"):
        lines.append(f"{row['controller']}: {row['ok_and_meets_targets [-]']} of {row['cases [-]']} cases ok and within "
                     f"the thesis's targets ({100 * row['fraction_meeting_targets [-]']:.1f} %), {row['ok [-]']} ok")
        if row["worst_case"] is not None:
            lines.append(f"  worst: {row['worst_case']} {row['worst_status']}: {row['worst_message']}")
            lines.append(f"    {row['worst_perturbation']}")
    lines.append(result.message)
    return "\n".join(lines)
