"""A controller closed loop on the nonlinear six-bar, as `fbl control studies/thesis.yaml -c designed`.

    python examples/control.py [OUT]       # writes OUT/control_summary.csv (default results/examples/control)
"""

import sys
from pathlib import Path

import fbl_cli

ROOT = Path(__file__).resolve().parents[1]
out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/examples/control")

study = fbl_cli.load_study(ROOT / "studies" / "thesis.yaml")
result = fbl_cli.run_control(study, names=["designed"])
summary = result.to_frame()
for name, row in summary.set_index("controller").iterrows():
    print(f"{name}: {row['status']}, meets the thesis's targets: {row['meets_thesis_targets [-]']}, "
          f"step 1 rise {row['step1_rise_time [s]']:.3f} s, settling {row['step1_settling_time [s]']:.3f} s")
out.mkdir(parents=True, exist_ok=True)
summary.to_csv(out / "control_summary.csv", index=False)
print(f"wrote {out / 'control_summary.csv'}")
