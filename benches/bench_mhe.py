"""One MHE update of the three axes (px, py, yaw; 180 samples, 200 RANSAC iterations each):
rust/mhe through racer._native.mhe_fit against a straightforward numpy implementation of the
same algorithm (minimal-sample hypotheses, MSAC score, ridge refit on the inliers), which is
kept here as the baseline. Both run on one core (the machine's BLAS threads pinned to 1). A
table, not a timed test.

    .venv/bin/python benches/bench_mhe.py [--repeats N]
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from racer._native import mhe_fit  # noqa: E402

N, ITER = 180, 200
RIDGE = np.diag([0.1, 10.0])


def numpy_fit(t: np.ndarray, y: np.ndarray, t_ref: float, tau: float, rng: np.random.Generator) -> tuple[float, float, int]:
    """The baseline: each hypothesis fitted with np.linalg.solve on two random samples and
    scored on the whole buffer."""
    dt = t - t_ref
    a = np.column_stack([np.ones_like(dt), dt])
    best, best_score = np.linalg.solve(a.T @ a + RIDGE, a.T @ y), np.inf
    for _ in range(ITER):
        idx = rng.choice(len(y), 2, replace=False)
        x = np.linalg.solve(a[idx].T @ a[idx] + RIDGE, a[idx].T @ y[idx])
        score = np.minimum((y - a @ x) ** 2, tau * tau).sum()
        if score < best_score:
            best, best_score = x, score
    inl = np.abs(y - a @ best) <= tau
    x = np.linalg.solve(a[inl].T @ a[inl] + RIDGE, a[inl].T @ y[inl])
    return float(x[0]), float(x[1]), int(inl.sum())


def buffers(seed: int) -> list[tuple[np.ndarray, np.ndarray, float]]:
    g = np.random.default_rng(seed)
    t = np.sort(g.uniform(-2.0, 0.0, N))
    out = []
    for off, vel, noise, tau in ((1.0, -0.3, 0.1, 0.5), (-0.5, 0.2, 0.1, 0.5), (0.05, 0.01, 0.02, 0.1)):
        y = off + vel * t + g.normal(0, noise, N)
        bad = g.random(N) < 0.3
        y[bad] += g.normal(0, 3.0, bad.sum())
        out.append((t, y, tau))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args()
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    except (AttributeError, OSError):
        pass
    rust_ms, weighted_ms, numpy_ms, agree = [], [], [], []
    rng = np.random.default_rng(0)
    for k in range(args.repeats):
        axes = buffers(k)
        t0 = time.perf_counter()
        fits = [mhe_fit(t, y, 0.0, iterations=ITER, inlier_threshold=tau, seed=k) for t, y, tau in axes]
        t1 = time.perf_counter()
        if k < max(10, args.repeats // 10):  # the baseline is slow: time fewer updates
            base = [numpy_fit(t, y, 0.0, tau, rng) for t, y, tau in axes]
            t2 = time.perf_counter()
            numpy_ms.append((t2 - t1) * 1e3)
            agree.append(max(abs(f["offset"] - b[0]) for f, b in zip(fits, base)))
        rust_ms.append((t1 - t0) * 1e3)
        # as the estimator fits: each fix weighted by its gate's distance (here 14 m down to 2 m)
        w = 1.0 / (1.0 + (np.linspace(14.0, 2.0, N) / 5.0) ** 2) ** 2
        t3 = time.perf_counter()
        [mhe_fit(t, y, 0.0, iterations=ITER, inlier_threshold=tau, seed=k, weights=w) for t, y, tau in axes]
        weighted_ms.append((time.perf_counter() - t3) * 1e3)
    r, b = statistics.median(rust_ms), statistics.median(numpy_ms)
    print(f"MHE update of 3 axes, {N} samples, {ITER} iterations each, 30 % outliers, one core")
    print(f"{'implementation':28s} {'median ms':>10s} {'p90 ms':>8s} {'updates':>8s}")
    print(f"{'rust/mhe (racer._native)':28s} {r:10.3f} {np.percentile(rust_ms, 90):8.3f} {len(rust_ms):8d}")
    print(f"{'rust/mhe, distance-weighted':28s} {statistics.median(weighted_ms):10.3f} {np.percentile(weighted_ms, 90):8.3f} {len(weighted_ms):8d}")
    print(f"{'numpy baseline':28s} {b:10.3f} {np.percentile(numpy_ms, 90):8.3f} {len(numpy_ms):8d}")
    print(f"speed-up {b / r:.0f}x; largest offset difference between the two {max(agree):.3f} (same algorithm, different random draws)")


if __name__ == "__main__":
    main()
