"""Natural frequencies and stability with the motor held, as `fbl modes studies/thesis.yaml -a 1.5708`.

    python examples/modes.py [OUT]         # writes OUT/modes.csv (default results/examples/modes)
"""

import sys
from pathlib import Path

import fbl_cli

ROOT = Path(__file__).resolve().parents[1]
out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/examples/modes")

study = fbl_cli.load_study(ROOT / "studies" / "thesis.yaml")
for angle in (0.0, 1.5708):  # the home pose (a toggle) and the target of the first move
    held = fbl_cli.modes(study, angle=angle, count=None)  # every mode: the lowest may not oscillate
    if not held.success:
        sys.exit(f"modes at q = {angle} rad: {held.message}")
    f = ", ".join(f"{x:.0f}" for x in held.modes.oscillatory_frequencies()[:3])
    print(f"q = {angle:.4f} rad: {f} Hz; {held.modes.stability_message}")
out.mkdir(parents=True, exist_ok=True)
held.to_frame().to_csv(out / "modes.csv", index=False)
print(f"wrote {out / 'modes.csv'}")
