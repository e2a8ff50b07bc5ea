"""The thesis configuration by inverse dynamics, as `fbl simulate studies/thesis.yaml` computes it.

    python examples/simulate.py [OUT]      # writes OUT/timeseries.csv (default results/examples/simulate)
"""

import sys
from pathlib import Path

import fbl_cli

ROOT = Path(__file__).resolve().parents[1]
out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/examples/simulate")

study = fbl_cli.load_study(ROOT / "studies" / "thesis.yaml")
run = fbl_cli.simulate(study)  # the study's pattern, FFR-RR
if not run.success:
    sys.exit(f"simulation failed: {run.message}")
out.mkdir(parents=True, exist_ok=True)
run.to_frame().to_csv(out / "timeseries.csv", index=False)
print(f"{run.pattern}: peak torque {run.metrics['peak_torque [N m]']:.4f} N m, "
      f"RMS {run.metrics['rms_torque [N m]']:.4f} N m; wrote {out / 'timeseries.csv'}")
