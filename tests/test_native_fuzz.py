"""The bindings under hostile values (seeded random and adversarial): every call ends, quickly,
with a finite result or one of racer's errors; never a panic, a hang or a NaN called a success.
RACER_FUZZ_SCALE multiplies the number of calls, RACER_FUZZ_CALLS sets a least number per loop
(benches/fuzz_native.py: a million and more per binding, counted into RACER_FUZZ_REPORT)."""

from __future__ import annotations

import json
import math
import os
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from racer import _native as n
from racer.errors import RacerError
from racer.sim.vehicle import load_vehicle, native_params

ODD = [0.0, -0.0, 1e-300, -1e-300, 1e300, -1e300, math.inf, -math.inf, math.nan, 1.0, -1.0, 0.5, 1e9, -1e9]
LENS = (574.0, 574.0, 594.0, 310.0, (0.056, -0.016, 0.0, 0.0))
SCALE = max(1, int(os.environ.get("RACER_FUZZ_SCALE", "1")))
MIN_CALLS = max(0, int(os.environ.get("RACER_FUZZ_CALLS", "0")))
CALLS: Counter = Counter()  # calls made, per binding


def rounds(base: int) -> range:
    return range(max(base * SCALE, MIN_CALLS))


@pytest.fixture(autouse=True)
def _report_calls():
    """Adds this test's calls per binding to RACER_FUZZ_REPORT (a JSON file), when it is set."""
    CALLS.clear()
    yield
    path = os.environ.get("RACER_FUZZ_REPORT")
    if path:
        total = Counter(json.loads(Path(path).read_text())) if os.path.exists(path) else Counter()
        total.update(CALLS)
        Path(path).write_text(json.dumps(dict(total)))


def odd(rng: np.random.Generator, shape: tuple[int, ...], scale: float = 1000.0) -> np.ndarray:
    """Mostly ordinary numbers, some of them the values that break code."""
    a = rng.normal(0.0, scale, size=shape)
    hits = rng.random(shape) < 0.15
    a[hits] = rng.choice(ODD, size=int(hits.sum()))
    return a


def finite(x: object) -> bool:
    if isinstance(x, (float, int, np.floating)):
        return math.isfinite(float(x))
    if isinstance(x, np.ndarray):
        return bool(np.isfinite(x).all()) if x.dtype.kind == "f" else True
    if isinstance(x, (tuple, list)):
        return all(finite(v) for v in x if v is not None)
    if isinstance(x, dict):
        return all(finite(v) for k, v in x.items() if k != "rms")
    return True


def call(fn, *args, **kwargs):  # noqa: ANN001, ANN201
    """The result, or None when racer's own error said no."""
    CALLS[fn.__name__] += 1
    try:
        return fn(*args, **kwargs)
    except RacerError:
        return None


def test_gate_fix_never_calls_nonsense_a_fix():
    rng = np.random.default_rng(1)
    near = np.array([[8.0, y, z] for s in (1.05, 0.75) for y, z in ((-s, -2 - s), (s, -2 - s), (s, -2 + s), (-s, -2 + s))])
    far = near + [0.2, 0.0, 0.0]
    bfc = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    fixes = 0
    for k in rounds(1500):
        corners = odd(rng, (8, 2)) if k % 3 else np.full((8, 2), rng.choice([0.0, 600.0, 1e9]))
        usable = rng.random(8) < 0.8
        t0 = time.perf_counter()
        f = call(n.gate_fix, corners, usable, near, far, float(rng.choice(ODD)), float(rng.normal()), bfc, [0.1, 0.0, 0.0], LENS,
                 odd(rng, (3,), 5.0).tolist(), float(rng.normal()), silhouette_rounds=int(rng.integers(0, 4)), max_iter=int(rng.integers(1, 60)),
                 drop_outlier=None if k % 4 == 0 else (float(rng.choice(ODD)) if k % 4 == 1 else 0.0, float(rng.choice([0.5, 1.0, math.nan, -1.0, 1e9])), int(rng.integers(0, 9))))
        assert time.perf_counter() - t0 < 0.5
        if f is not None:
            fixes += 1
            pos, yaw, rms, used, _ocv, dist, dropped, rms_all = f
            assert finite(pos) and math.isfinite(yaw) and used >= 3 and dist <= 200.0, f
            assert (rms_all == rms) if dropped is None else (0 <= dropped < 8 and used >= 4 and math.isfinite(rms_all)), f
    with pytest.raises(RacerError):  # an endless refinement is refused, not run
        n.gate_fix(np.full((8, 2), 600.0), np.ones(8, bool), near, far, 0.0, 0.0, bfc, [0.1, 0, 0], LENS, [0, 0, -2], 0.0, silhouette_rounds=2**64 - 1)
    with pytest.raises(RacerError):  # all eight corners on one pixel: no fix 5 km away
        n.gate_fix(np.full((8, 2), 600.0), np.ones(8, bool), near, far, 0.0, 0.0, bfc, [0.1, 0, 0], LENS, [0, 0, -2], 0.0)


def test_mhe_fit_is_finite_or_refuses():
    rng = np.random.default_rng(2)
    for k in rounds(1500):
        m = int(rng.integers(0, 40))
        t = np.sort(odd(rng, (m,), 10.0)) if k % 4 else np.linspace(1e300, 2e300, m)
        v = odd(rng, (m,), 3.0)
        w = np.abs(odd(rng, (m,), 1.0)) if k % 2 else None
        fit = call(n.mhe_fit, t, v, float(rng.choice(ODD[:6] + [3.0])), iterations=int(rng.integers(1, 300)), min_samples=int(rng.integers(1, 8)), seed=k, weights=w)
        if fit is not None:
            assert finite(fit), fit
    with pytest.raises(RacerError):
        n.mhe_fit(np.arange(10.0), np.zeros(10), 0.0, iterations=10**9)


def test_snake_gate_and_the_prior_end_on_any_mask():
    rng = np.random.default_rng(3)
    for k in rounds(300):
        h, w = int(rng.integers(1, 240)), int(rng.integers(1, 240))
        kind = k % 4
        mask = (rng.random((h, w)) < rng.random()).astype(np.uint8) * 255 if kind == 0 else np.full((h, w), 255 * (kind == 1), np.uint8)
        if kind == 3:
            with np.errstate(over="ignore"):  # 1e300 becomes inf in float32, as hostile as intended
                mask = odd(rng, (h, w), 1.0).astype(np.float32)
        t0 = time.perf_counter()
        det = call(n.snake_gate, mask, roll_rad=float(rng.choice(ODD)), grid_stride=int(rng.integers(1, 30)), step_px=int(rng.integers(1, 9)),
                   max_step_px=int(rng.integers(1, 20)), gap_px=int(rng.integers(0, 4)))
        assert time.perf_counter() - t0 < 0.5
        found = det is not None and det.found
        if found:
            assert np.isfinite(det.corners[det.valid]).all()
        # the prior judges the detection when there is one, hostile corners otherwise
        corners, valid = (det.corners, det.valid) if found else (odd(rng, (8, 2)), rng.random(8) < 0.7)
        got = call(n.judge_gate_corners, corners, valid, odd(rng, (8, 2)), rng.random(8) < 0.7)
        if got is not None and np.isfinite(corners[valid]).all():
            assert np.isfinite(got[0][got[2]]).all(), got


def test_projections_and_the_simulator_bound_their_inputs():
    rng = np.random.default_rng(4)
    for _ in rounds(500):
        pts = odd(rng, (int(rng.integers(0, 20)), 3), 10.0)
        uv, front = n.project_fisheye(pts, LENS)
        CALLS["project_fisheye"] += 1
        assert np.isfinite(uv[front]).all()
        quads = odd(rng, (int(rng.integers(0, 10)), 4, 3), 10.0)
        points, starts = n.project_quads(quads, LENS, 0.05, 12.0, 64, (1199.5, 719.5))
        CALLS["project_quads"] += 1
        assert np.isfinite(points).all() and starts[-1] == len(points)
    sim = n.QuadSimulator(native_params(load_vehicle(), 1.225), [0.0, 0.0, -1.0], 0.0, 1)
    for t in (math.inf, math.nan, 1e12):
        with pytest.raises(RacerError):
            sim.advance_to(t)
    sim.advance_to(0.1)
    assert sim.time_s == pytest.approx(0.1)


def test_the_small_geometry_bindings_are_finite_or_refuse():
    rng = np.random.default_rng(5)
    for _ in rounds(500):
        px = odd(rng, (int(rng.integers(0, 12)), 2))
        rays = n.normalize_fisheye(px, LENS)
        CALLS["normalize_fisheye"] += 1
        assert rays.shape == px.shape
        near, far = odd(rng, (8, 2)), odd(rng, (8, 2))
        sil = call(n.frame_silhouette_px, near, far)
        if sil is not None:
            ok = np.isfinite(near).all() and np.isfinite(far).all() and (np.abs(near) < 1e6).all() and (np.abs(far) < 1e6).all()
            assert not ok or np.isfinite(sil).all(), (near, far, sil)
        obj = odd(rng, (8, 3), 2.0)
        got = call(n.pnp_inputs, odd(rng, (8, 2)), rng.random(8) < 0.8, obj, LENS)
        if got is not None:
            o, pts, which, start = got
            assert np.isfinite(o).all() and np.isfinite(pts).all() and len(o) == int(which.sum())
            assert start is None or (np.isfinite(start[0]).all() and np.isfinite(start[1]).all())


def test_the_renderer_the_log_and_the_simulator_bindings_end_on_any_input():
    """fill_polygons, judge_gate_in_image, mcap_row_records, base64 and the simulator's
    command: hostile values give a bounded result or racer's error, never a non-finite success."""
    rng = np.random.default_rng(6)
    layout = n.RowLayout([("t_s", 0, "number", 1), ("v", 1, "array", 3), ("ok", 4, "bool", 1)], 5)
    gate = np.array([[0.0, y, z] for y, z in ((-1, -3), (1, -3), (1, -1), (-1, -1))] * 2) + [8.0, 0.0, 0.0]
    sim = n.QuadSimulator(native_params(load_vehicle(), 1.225), [0.0, 0.0, -5.0], 0.0, 1, on_ground=False)
    for k in rounds(500):
        h, w = int(rng.integers(1, 64)), int(rng.integers(1, 64))
        image = np.zeros((h, w, 3) if k % 2 else (h, w), np.uint8)
        pts = odd(rng, (int(rng.integers(0, 16)), 2), 40.0)
        cuts = np.sort(rng.integers(0, len(pts) + 1, size=int(rng.integers(0, 4))))
        starts = np.concatenate([[0], cuts, [len(pts)]]).astype(np.int64)
        values = rng.integers(0, 256, size=(len(starts) - 1, image.shape[2] if image.ndim == 3 else 1), dtype=np.uint8)
        call(n.fill_polygons, image, pts, starts, values)
        det = n.SnakeGateDetection(odd(rng, (8, 2)), rng.random(8) < 0.7)
        rot = odd(rng, (3, 3), 1.0) if k % 3 == 0 else np.eye(3)[[1, 2, 0]].T
        got = call(n.judge_gate_in_image, det, gate, rot, odd(rng, (3,), 3.0), LENS, tuple(odd(rng, (3,), 300.0)), float(rng.choice(ODD)), bool(k % 2))
        if got is not None and np.isfinite(det.corners[det.valid]).all():
            assert np.isfinite(got[0][got[1]]).all(), got
        rows = odd(rng, (int(rng.integers(0, 8)), 5), 1e3)
        rec = call(n.mcap_row_records, layout, rows, int(rng.integers(0, 2**16)), int(rng.integers(0, 2**32)))
        if rec is not None:
            data, index = rec
            assert len(index) == len(rows)
            for (_t, off), end in zip(index.tolist(), index[1:, 1].tolist() + [len(data)]):
                # a message record: opcode, length, channel, sequence, two times, then the JSON
                json.loads(data[off + 31 : end], parse_constant=lambda c: pytest.fail(f"{c} in a log record"))
        data = rng.bytes(int(rng.integers(0, 300)))
        CALLS["base64"] += 1
        assert n.base64(data) == __import__("base64").b64encode(data)
        shifts = [(int(a), int(b)) for a, b in rng.integers(-80, 80, size=(int(rng.integers(0, 8)), 2))] + ([(2**62, -(2**62))] if k % 7 == 0 else [])
        before = image.copy()
        call(n.blur_passes, image, shifts)
        assert image.shape == before.shape
        if not shifts or all(abs(dx) >= w or abs(dy) >= h for dx, dy in shifts):
            assert np.array_equal(image, before)  # no pixel had another to average with
        shape = image.shape if k % 5 else (h + 1,) + image.shape[1:]
        gain, add, sub = (rng.integers(0, 256, size=shape, dtype=np.uint8) for _ in range(3))
        CALLS["vignette_and_noise"] += 1
        try:
            n.vignette_and_noise(image, gain, add, sub)
            took = True
        except RacerError:
            took = False
        assert took == (shape == image.shape), (shape, image.shape)
        sim.set_command(*(float(v) for v in rng.choice(ODD, 4)))
        CALLS["QuadSimulator.set_command + advance_to"] += 1
        sim.advance_to(sim.time_s + 0.005)
        assert np.isfinite(sim.state_row()).all()
        sim.drain_imu(), sim.drain_range(), sim.drain_truth()
    det = n.SnakeGateDetection(np.full((8, 2), 80.0), np.ones(8, bool))
    for crop, rot, cam in (((0.0, 0.0, math.nan), np.eye(3), [0.0, 0.0, 0.0]), ((0.0, 0.0, 1.0), np.full((3, 3), math.nan), [0.0, 0.0, 0.0]),
                           ((0.0, 0.0, 1.0), np.eye(3), [math.inf, 0.0, 0.0])):
        with pytest.raises(RacerError):  # a pose that is not a number gives no judgement, never NaN corners called usable
            n.judge_gate_in_image(det, gate, rot, cam, LENS, crop)


def test_the_referee_screen_ends_on_any_batch_and_odd_marks_every_sample_that_is_not_a_number():
    rng = np.random.default_rng(9)
    for k in rounds(300):
        g = int(rng.integers(0, 5))
        gates = [(tuple(odd(rng, (3,), 10.0)), odd(rng, (3, 3), 1.0).tolist(), odd(rng, (6, 3), 2.0).tolist(), np.abs(odd(rng, (6, 3), 0.5)).tolist(),
                  float(rng.choice(ODD))) for _ in range(g)]
        limits = (*(float(v) for v in rng.choice(ODD, 4)), tuple(odd(rng, (2,), 20.0)), tuple(odd(rng, (2,), 20.0)), float(rng.choice(ODD)))
        screen = n.RefereeScreen(gates, limits)
        p = odd(rng, (int(rng.integers(0, 9)), 3), 30.0)
        last = None if k % 3 == 0 else odd(rng, (g + (k % 7 == 1),), 1.0)
        CALLS["RefereeScreen.screen"] += 1
        try:
            q, air, flagged = screen.screen(p, bool(k % 2), last)
        except RacerError:
            assert last is not None and len(last) != g  # the one refusal: a last_x of the wrong length
            continue
        assert q.shape == (len(p), g, 3) and air.shape == flagged.shape == (len(p),)
        assert flagged[~np.isfinite(p).all(axis=1)].all()  # a sample that is not a number always goes to the rules
