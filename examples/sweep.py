"""Patterns by inverse dynamics side by side, as `fbl sweep studies/thesis.yaml --patterns ...` computes them.

    python examples/sweep.py [OUT]         # writes OUT/sweep.csv (default results/examples/sweep)
"""

import sys
from pathlib import Path

import fbl_cli

ROOT = Path(__file__).resolve().parents[1]
out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/examples/sweep")

study = fbl_cli.load_study(ROOT / "studies" / "thesis.yaml")
result = fbl_cli.run_sweep(study, patterns=["RRR-RR", "FFR-RR", "FFF-FF"], jobs=1)
print(result.message)
table = result.to_frame()
print(table[["pattern", "status", "peak_torque [N m]", "rms_torque [N m]"]].to_string(index=False))
out.mkdir(parents=True, exist_ok=True)
table.to_csv(out / "sweep.csv", index=False)
print(f"wrote {out / 'sweep.csv'}")
sys.exit(0 if result.success else 1)
