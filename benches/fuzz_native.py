"""The native bindings fuzzed at length: tests/test_native_fuzz.py's seeded hostile calls times
a scale (default 300: about 1.7 million calls, 450 000 of them to gate_fix and mhe_fit each), with
the time it took. A table, not a timed test; any failure is printed by pytest and exits non-zero.

    .venv/bin/python benches/fuzz_native.py [--scale N]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

CALLS_PER_SCALE = {"gate_fix": 1500, "mhe_fit": 1500, "snake_gate (+ judge_gate_corners)": 300, "project_fisheye + project_quads": 1000,
                   "normalize_fisheye + frame_silhouette_px + pnp_inputs": 1500}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=int, default=300)
    args = ap.parse_args()
    test = Path(__file__).resolve().parent.parent / "tests" / "test_native_fuzz.py"
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(test)], env=os.environ | {"RACER_FUZZ_SCALE": str(args.scale)})
    wall = time.perf_counter() - t0
    print(f"native fuzz at scale {args.scale}: {'all passed' if res.returncode == 0 else 'FAILURES above'} in {wall:.0f} s")
    print(f"{'binding':38s} {'calls':>10s}")
    for name, n in CALLS_PER_SCALE.items():
        print(f"{name:38s} {n * args.scale:10d}")
    sys.exit(res.returncode)


if __name__ == "__main__":
    main()
