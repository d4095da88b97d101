"""The real-time flight program on this machine: `racer fly --realtime` over seeds, with the
full log, and the figures issue 12 asks for: finishes, the vision thread's rate, the control
thread's period jitter (p99 of |period - 20 ms|), processing times, and the latency from a
frame's exposure to the first command that used its fix. A table, not a timed test.

    .venv/bin/python benches/bench_realtime.py [--track austin] [--seeds 10] [--state vision] [--model M]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from racer.campaigns.stats import wilson


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--track", default="austin")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--state", default="vision", choices=["vision", "truth"])
    ap.add_argument("--model", default=None, help="GateNet ONNX model (default: racer's)")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for seed in range(args.seeds):
            cmd = [sys.executable, "-m", "racer", "fly", "--realtime", "--track", args.track, "--state", args.state, "--seed", str(seed),
                   "--json", "--log", str(Path(d) / f"seed{seed}.mcap")] + (["--model", args.model] if args.model else [])
            res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
            try:
                out = json.loads(res.stdout)
            except json.JSONDecodeError:
                print(f"seed {seed}: no JSON (exit {res.returncode}): {res.stderr.strip()[-300:]}")
                continue
            t = out["threads"]
            rows.append({"seed": seed, "finished": bool(out.get("finished")), "vision_hz": t.get("vision", {}).get("rate_hz"),
                         "jitter": t["control"].get("jitter_ms_p99"), "control_proc_p99": t["control"].get("processing_ms_p99"),
                         "e2e_p50": t["end_to_end"].get("exposure_to_command_ms_p50"), "end": f"{out.get('end')}: {out.get('end_detail')}"})
            r = rows[-1]
            print(f"seed {seed:3d}: {'finished' if r['finished'] else 'NOT finished':12s} vision {r['vision_hz'] or 0:5.1f} Hz   "
                  f"control jitter p99 {r['jitter']:5.2f} ms   processing p99 {r['control_proc_p99']:5.2f} ms   exposure to command p50 {r['e2e_p50'] or 0:5.1f} ms"
                  + ("" if r["finished"] else f"   ({r['end']})"), flush=True)
    if not rows:
        sys.exit(1)
    k, n = sum(r["finished"] for r in rows), len(rows)
    lo, hi = wilson(k, n)

    def med(key: str) -> str:
        xs = [r[key] for r in rows if r[key] is not None]
        return f"{statistics.median(xs):.2f} (range {min(xs):.2f}-{max(xs):.2f})" if xs else "-"

    print(f"\n{args.track} on {args.state} in real time, {n} seeds")
    print(f"{'finishes':32s} {k}/{n} (95 % Wilson {lo:.2f}-{hi:.2f})")
    print(f"{'vision rate, Hz (median)':32s} {med('vision_hz')}")
    print(f"{'control jitter p99, ms':32s} {med('jitter')}")
    print(f"{'control processing p99, ms':32s} {med('control_proc_p99')}")
    print(f"{'exposure to command p50, ms':32s} {med('e2e_p50')}")


if __name__ == "__main__":
    main()
