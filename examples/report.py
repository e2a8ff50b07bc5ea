"""An HTML report of run folders, as `fbl report RUN_DIR --study studies/thesis.yaml`.

    python examples/report.py [OUT]        # a modes run folder in OUT, then OUT/report.html and report.md
"""

import sys
from pathlib import Path

import fbl_cli

ROOT = Path(__file__).resolve().parents[1]
out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/examples/report")

study_file = ROOT / "studies" / "thesis.yaml"
held = fbl_cli.modes(fbl_cli.load_study(study_file), angle=1.5708)
(out / "modes").mkdir(parents=True, exist_ok=True)
held.to_frame().to_csv(out / "modes" / "modes.csv", index=False)  # what fbl report knows a modes folder by
written = fbl_cli.report([out], study=study_file)
print("wrote " + ", ".join(str(p) for p in written))
