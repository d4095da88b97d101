"""The native bindings fuzzed at length: tests/test_native_fuzz.py's seeded hostile calls, at
least `--calls` to every binding (default a million), with the calls counted per binding and
the time it took. A table, not a timed test; any failure is printed by pytest and exits non-zero.

    .venv/bin/python benches/fuzz_native.py [--calls N]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=1_000_000, help="Calls to each binding, at least.")
    args = ap.parse_args()
    test = Path(__file__).resolve().parent.parent / "tests" / "test_native_fuzz.py"
    with tempfile.TemporaryDirectory() as d:
        report = Path(d) / "calls.json"
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(test)],
                             env=os.environ | {"RACER_FUZZ_CALLS": str(args.calls), "RACER_FUZZ_REPORT": str(report)})
        wall = time.perf_counter() - t0
        calls = json.loads(report.read_text()) if report.exists() else {}
    print(f"native fuzz, at least {args.calls} calls a binding: {'all passed' if res.returncode == 0 else 'FAILURES above'} in {wall:.0f} s")
    print(f"{'binding':24s} {'calls':>10s}")
    for name, k in sorted(calls.items()):
        print(f"{name:24s} {k:10d}")
    sys.exit(res.returncode)


if __name__ == "__main__":
    main()
