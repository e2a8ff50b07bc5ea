"""The thesis study made cheap, shared by the tests that run the CLI and the reports."""

from pathlib import Path

import yaml

THESIS = Path(__file__).resolve().parents[1] / "studies" / "thesis.yaml"


def small_study_dict() -> dict:
    """4 LPM units per link, one 0.1 s quintic move to 0.3 rad with 0.05 s hold, 1 ms step."""
    data = yaml.safe_load(THESIS.read_text(encoding="utf-8"))
    for link in data["links"].values():
        link["lpm_units"] = 4
    data["reference"] = {"start": 0.0, "segments": [
        {"target": 0.3, "duration": 0.1, "hold": 0.05, "profile": "quintic"}]}
    data["integrator"]["step"] = 1e-3
    return data
