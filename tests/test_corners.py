"""Snake-gate, the gate-prior and PnP on rendered masks with known corners."""

import math
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from racer._native import SnakeGateDetection, gate_fix, judge_gate_in_image, snake_gate, pnp_inputs
from racer.camera import load_camera_set
from racer.errors import GeometryError, ParameterError, RacerError
from racer.geometry import euler_from_matrix
from racer.sim.render import CameraPose, Effects, Renderer
from racer.sim.scenery import build_scene, environment
from racer.track import load_track
from racer.training.dataset import sample_pose
from racer.vision.config import GateNetConfig
from racer.vision.contour_baseline import contour_corners
from racer.vision.gate_prior import GatePrior, prior_for_map, project_gate
from racer.vision.pipeline import MASK_PX, CropMap, camera_roll_in_image
from racer.vision.pnp import solve
from racer.vision.preprocess import centre_crop_square

BARE = Effects(blur=False, noise=False, vignette=False)


@pytest.fixture(scope="module")
def world():
    cam = load_camera_set().active("right")
    track = load_track("austin")
    scene = build_scene(track, environment("washington_hall"), seed=1)
    return cam, track, Renderer(cam, scene), CropMap.for_camera(cam)


def look_at(pos, target, roll_rad):
    """world_from_camera (OpenCV axes) looking at target, turned by roll_rad about the axis."""
    z = (target - pos) / np.linalg.norm(target - pos)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = math.cos(roll_rad), math.sin(roll_rad)
    return np.stack([c * x + s * y, -s * x + c * y, z], axis=1)


def mask_360(frame):
    return cv2.resize(centre_crop_square(frame.mask), (MASK_PX, MASK_PX), interpolation=cv2.INTER_AREA)


def nearest_whole_gate(frame, track, cam_pos, crop):
    """Index of the nearest gate whose 8 corners are visible and inside the crop, or None."""
    best = None
    for g in track.gates:
        if not frame.corners_visible[g.index].all():
            continue
        uv = crop.to_mask(frame.silhouette_px[g.index])
        if (uv < 0).any() or (uv >= MASK_PX).any():
            continue
        d = np.linalg.norm(g.center_ned_m - cam_pos)
        if best is None or d < best[0]:
            best = (d, g.index)
    return None if best is None else best[1]


def rendered_cases(world, n, seed):
    cam, track, r, crop = world
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        rot_b, pos_b, _v, _w, target = sample_pose(rng, track, cam, r.scene.hall.x_m, r.scene.hall.y_m)
        if target < 0:
            continue
        rot_c, pos_c = cam.world_from_camera(rot_b, pos_b)
        frame = r.render(CameraPose(rot_c, pos_c), BARE)
        gi = nearest_whole_gate(frame, track, pos_c, crop)
        if gi is not None:
            out.append((rot_b, pos_b, rot_c, pos_c, frame, gi))
    return out


def test_snake_gate_corners_within_2_px_median_at_360(world):
    cam, track, r, crop = world
    errors, raw_errors, reads, refine_reads, banks = [], [], [], [], []
    for rot_b, _pb, rot_c, _pc, frame, gi in rendered_cases(world, 60, seed=11):
        m = mask_360(frame)
        det = snake_gate(m, roll_rad=camera_roll_in_image(rot_c))
        raw = snake_gate(m, roll_rad=camera_roll_in_image(rot_c), refine=False)
        reads.append(det.pixels_read / m.size)
        refine_reads.append(det.refine_pixels_read / m.size)
        banks.append(abs(euler_from_matrix(rot_b)[0]))
        if not det.found:
            continue
        truth = crop.to_mask(frame.silhouette_px[gi])
        e = np.linalg.norm(det.corners - truth, axis=1)
        errors.extend(e[det.valid])
        raw_errors.extend(np.linalg.norm(raw.corners - truth, axis=1)[raw.valid])
    print(f"exact masks: corner error median {np.median(errors):.2f} px refined, {np.median(raw_errors):.2f} px snake alone; "
          f"reads {100 * np.median(reads):.2f} % + {100 * np.median(refine_reads):.2f} % refining")
    assert max(banks) > math.radians(40)  # banked poses are in the set
    assert len(errors) > 200
    assert np.median(errors) <= 2.0 and np.median(raw_errors) <= 2.0
    assert np.median(reads) <= 0.02  # the snake's own reads (paper: 1.64 %)
    assert np.median(refine_reads) <= 0.005


@pytest.mark.parametrize("roll_deg", [45.0, 60.0])
def test_banked_beyond_45_deg_keeps_the_corner_order(world, roll_deg):
    cam, track, r, crop = world
    gate = track.gates[2]
    n = gate.normal_ned
    pos_c = gate.center_ned_m - 6.0 * n + np.array([0.0, 0.0, 0.3])
    rot_c = look_at(pos_c, gate.center_ned_m, math.radians(roll_deg))
    frame = r.render(CameraPose(rot_c, pos_c), BARE)
    det = snake_gate(mask_360(frame), roll_rad=camera_roll_in_image(rot_c))
    truth = crop.to_mask(frame.silhouette_px[2])
    assert ((truth > 2) & (truth < MASK_PX - 3)).all()  # the whole gate is in the crop
    e = np.linalg.norm(det.corners - truth, axis=1)
    assert det.valid[:4].all()
    assert np.median(e[det.valid]) < 2.5
    # without de-rotation the order mixes up at these banks
    plain = snake_gate(mask_360(frame), roll_rad=0.0)
    e0 = np.linalg.norm(plain.corners - truth, axis=1)
    assert np.nanmedian(e0) > np.median(e[det.valid])


def test_gate_cut_by_the_border_marks_its_corners(world):
    """One gate alone (with others touching it in the image a walk can end on their frame;
    that is the gate-prior's to catch)."""
    import dataclasses

    cam, track, _r, crop = world
    gate = track.gates[0]
    alone = dataclasses.replace(track, gates=(gate,))
    r = Renderer(cam, build_scene(alone, environment("washington_hall"), seed=1, pillars=0))
    n = gate.normal_ned
    lateral = np.array([-n[1], n[0], 0.0])
    rng = np.random.default_rng(0)
    hit = 0
    for side in np.linspace(-3.0, 3.0, 13):
        pos = gate.center_ned_m - 3.0 * n + side * lateral
        cam_yaw = math.atan2(cam.body_from_camera[1, 2], cam.body_from_camera[0, 2])
        from racer.geometry import matrix_from_euler

        rot_b = matrix_from_euler(0.0, math.radians(-15), gate.yaw_rad - cam_yaw + rng.normal(0, 0.3))
        rot_c, pos_c = cam.world_from_camera(rot_b, pos)
        frame = r.render(CameraPose(rot_c, pos_c), BARE)
        truth = crop.to_mask(frame.silhouette_px[0])
        outside = (truth < -5).any(axis=1) | (truth >= MASK_PX + 5).any(axis=1)  # clearly out
        if not (outside[:4].any() and (~outside[:4]).any()):
            continue
        det = snake_gate(mask_360(frame), roll_rad=camera_roll_in_image(rot_c))
        if not det.found:
            continue
        hit += 1
        # corners outside the crop are never reported valid
        assert not (det.valid[:4] & outside[:4]).any()
    assert hit >= 2


def test_bindings_take_any_layout_and_fail_cleanly():
    m = np.zeros((200, 300), np.uint8)
    cv2.rectangle(m, (50, 40), (250, 180), 255, -1)
    cv2.rectangle(m, (80, 70), (220, 150), 0, -1)
    base = snake_gate(m)
    assert base.found and base.valid.all()
    assert np.allclose(base.corners[0], [50, 40], atol=1.0) and np.allclose(base.corners[6], [220, 150], atol=1.0)
    prob = snake_gate(m.astype(np.float32) / 255.0)
    assert np.allclose(prob.corners, base.corners)
    wide = np.zeros((200, 600), np.uint8)
    wide[:, ::2] = m
    strided = snake_gate(wide[:, ::2])
    assert np.allclose(strided.corners, base.corners)
    for bad in (np.zeros((0, 0), np.uint8), np.full((50, 50), 255, np.uint8), np.zeros((1, 1), np.uint8), np.full((1, 1), 255, np.uint8)):
        out = snake_gate(bad)
        assert out.corners.shape == (8, 2)
    with pytest.raises(ParameterError, match="uint8 or float32"):
        snake_gate(np.zeros((4, 4, 3), np.uint8))
    assert issubclass(ParameterError, RacerError) and issubclass(GeometryError, RacerError)
    # the gate-prior's and PnP's one-call bindings name what is wrong
    lens = (400.0, 400.0, 600.0, 360.0, (0.0, 0.0, 0.0, 0.0))
    eye, p8 = np.eye(3), np.zeros((8, 2))
    with pytest.raises(ParameterError, match=r"corners_world must be \(8, 3\)"):
        judge_gate_in_image(SnakeGateDetection(p8, np.ones(8, bool)), np.zeros((4, 3)), eye, (0.0, 0.0, 0.0), lens, (0.0, 0.0, 1.0))
    with pytest.raises(ParameterError, match="valid must have 8 flags"):
        SnakeGateDetection(p8, np.ones(7, bool))
    # a detection made from other corners holds them as given
    flags = np.arange(8) % 3 != 0
    own = SnakeGateDetection(base.corners + 0.25, flags)
    assert np.array_equal(own.corners, base.corners + 0.25) and np.array_equal(own.valid, flags) and own.found
    assert not SnakeGateDetection(p8, np.zeros(8, bool)).found and "valid corners=8" in repr(base)
    with pytest.raises(ParameterError, match="usable must have 8 flags"):
        pnp_inputs(p8, np.ones(7, bool), np.zeros((8, 3)), lens)
    with pytest.raises(ParameterError, match=r"body_from_camera must be \(3, 3\)"):
        gate_fix(p8, np.ones(8, bool), np.zeros((8, 3)), np.zeros((8, 3)), 0.0, 0.0, np.eye(2), (0.0, 0.0, 0.0), lens, (0.0, 0.0, 0.0), 0.0)
    with pytest.raises(GeometryError, match="at least 3"):
        gate_fix(np.full((8, 2), np.nan), np.ones(8, bool), np.zeros((8, 3)), np.zeros((8, 3)), 0.0, 0.0, eye, (0.0, 0.0, 0.0), lens, (0.0, 0.0, 0.0), 0.0)
    with pytest.raises(ParameterError, match="silhouette_corners must have 8 flags"):
        gate_fix(p8, np.ones(8, bool), np.zeros((8, 3)), np.zeros((8, 3)), 0.0, 0.0, eye, (0.0, 0.0, 0.0), lens, (0.0, 0.0, 0.0), 0.0,
                 silhouette_corners=np.ones(4, bool))


def test_snake_gate_is_as_accurate_as_the_contour_baseline(world):
    cam, track, r, crop = world
    snake_err, contour_err = [], []
    for _rb, _pb, rot_c, _pc, frame, gi in rendered_cases(world, 25, seed=5):
        m = mask_360(frame)
        truth = crop.to_mask(frame.silhouette_px[gi])
        roll = camera_roll_in_image(rot_c)
        det = snake_gate(m, roll_rad=roll)
        if det.found:
            snake_err.extend(np.linalg.norm(det.corners - truth, axis=1)[det.valid])
        corners, valid = contour_corners(m, roll)
        contour_err.extend(np.linalg.norm(corners - truth, axis=1)[valid])
    assert np.median(snake_err) <= np.median(contour_err) + 0.5


def test_gate_prior_accepts_rejects_corrects_and_recovers():
    truth = np.array([[100, 100], [200, 100], [200, 200], [100, 200], [120, 120], [180, 120], [180, 180], [120, 180]], float)
    front = np.ones(8, bool)
    prior = GatePrior()
    r = prior.step(0.0, truth, np.ones(8, bool), truth, front)
    assert r.accepted.all() and not r.corrected.any()
    bad = truth.copy()
    bad[2] += [40, 35]  # snake-gate ran into another gate: this corner and its neighbours fail
    r = prior.step(0.1, bad, np.ones(8, bool), truth * 1.02, front)
    assert not r.accepted[1:4].any() and r.accepted[0] and r.accepted[4:].all()
    flagged = np.ones(8, bool)
    flagged[2] = False  # snake-gate flagged it (the gate is cut by the border there)
    r = prior.step(0.2, bad, flagged, truth * 1.02 + 3.0, front)
    assert r.accepted[[0, 1, 3]].all() and not r.accepted[2] and r.corrected[2]
    assert np.linalg.norm(r.corners_px[2] - truth[2]) < 6.0
    # the estimate too far from the gate by 40 %: the paper's bare size check rejects every
    # corner, matched to the detection's size within 1.3x they all pass
    r = GatePrior(scale_tolerance=0.0).step(0.0, truth, np.ones(8, bool), truth * 1.4, front)
    assert not r.accepted.any()
    assert GatePrior().step(0.0, truth, np.ones(8, bool), truth * 1.4, front).accepted.all()
    # a prior that is far off (twice the size): nothing accepted, then after 2 s the detections are taken as they are
    off = truth * 2.0
    for k in range(25):
        r = prior.step(0.3 + 0.1 * k, truth, np.ones(8, bool), off, front)
    assert r.recovering and r.accepted.all() and prior.counts.recoveries == 1
    assert prior.counts.rejected > 0 and prior.counts.corrected >= 1


def test_a_map_declared_metres_off_has_a_prior_that_recovers_in_a_tenth_of_a_second():
    """The shape of a gate seen from an estimate metres off fails the check; for a map that
    declares such errors the detections are taken after 0.1 s, for an exact one after 2 s."""
    truth = np.array([[100, 100], [200, 100], [200, 200], [100, 200], [120, 120], [180, 120], [180, 180], [120, 180]], float)
    front = np.ones(8, bool)
    exact, uncertain = prior_for_map(0.0), prior_for_map(3.0)
    assert exact.recovery_s == 2.0 and uncertain.recovery_s == pytest.approx(0.1)
    assert prior_for_map(0.0, 20.0).recovery_s == pytest.approx(0.1)  # gates that may be turned, the same
    taken = {}
    for name, prior in (("exact", exact), ("uncertain", uncertain)):
        for k in range(40):  # 60 Hz frames of a gate the prior expects twice as large
            if prior.step(k / 60, truth, np.ones(8, bool), truth * 2.0, front).accepted.all():
                taken.setdefault(name, k / 60)
    assert taken == {"uncertain": pytest.approx(0.1 + 1 / 60, abs=0.02)}


def test_on_the_way_to_the_first_gate_the_prior_rejects_the_right_shape_in_the_wrong_place():
    """A gate of the first gate's size and shape two gate sizes aside in the image (a hairpin's
    return leg seen from the podium) is rejected before the first gate, half a size aside it
    is accepted, and after the first gate the place is not checked (map errors move gates)."""
    truth = np.array([[100, 100], [200, 100], [200, 200], [100, 200], [120, 120], [180, 120], [180, 180], [120, 180]], float)
    front = np.ones(8, bool)
    prior = GatePrior()
    r = prior.step(0.0, truth + [200.0, 0.0], np.ones(8, bool), truth, front, gate_index=0)
    assert not r.usable.any() and r.accepted_bits == 0 and prior.counts.misplaced == 1
    r = prior.step(0.1, truth + [50.0, 0.0], np.ones(8, bool), truth, front, gate_index=0)
    assert r.usable.all() and prior.counts.misplaced == 1
    r = prior.step(0.2, truth + [200.0, 0.0], np.ones(8, bool), truth, front, gate_index=1)
    assert r.usable.all() and prior.counts.misplaced == 1
    assert GatePrior(position_tolerance=0.0).step(0.0, truth + [200.0, 0.0], np.ones(8, bool), truth, front, gate_index=0).usable.all()


def test_gate_prior_in_one_call_judges_as_the_two_step_path(world):
    """The pipeline's fused call (mask pixels in, projection inside) against project_gate +
    step, frame by frame, through a wrong detection, a flagged corner and a recovery."""
    cam, track, r, crop = world
    rng = np.random.default_rng(5)
    fused, plain = GatePrior(), GatePrior()
    agreed = 0
    for k, (rot_b, pos_b, rot_c, pos_c, frame, gi) in enumerate(rendered_cases(world, 40, seed=3)):
        gate = track.gates[gi]
        est_c = pos_c + rng.normal(0, 0.2, 3)  # the estimate is off a little
        truth_mask = crop.to_mask(frame.silhouette_px[gi]) + rng.normal(0, 0.7, (8, 2))
        if k % 5 == 0:
            truth_mask[2] += [30.0, 25.0]  # ran into another gate
        valid = np.ones(8, bool)
        valid[k % 8] = k % 3 != 0
        if 10 <= k < 36:
            est_c = gate.center_ned_m + 0.4 * (pos_c - gate.center_ned_m)  # the estimate jumps close: rejections, then a recovery
        if k in (3, 7):
            gate = replace(gate, index=0)  # the position check holds on the way to the first gate
            size = np.linalg.norm(truth_mask[:4] - np.roll(truth_mask[:4], -1, axis=0), axis=1).mean()
            truth_mask = truth_mask + [(0.5 if k == 3 else 2.5) * size, 0.0]  # the gate's shape half a size aside, and another gate 2.5 sizes aside
        a = fused.step_in_image(0.1 * k, SnakeGateDetection(truth_mask, valid), gate, cam, rot_c, est_c, crop.as_tuple)
        uv, front = project_gate(gate, cam, rot_c, est_c)
        b = plain.step(0.1 * k, crop.to_full(truth_mask), valid, uv, front, gate.index)
        assert np.array_equal(a.usable, b.usable) and a.accepted_bits == b.accepted_bits and a.corrected_bits == b.corrected_bits, k
        assert np.allclose(a.corners_px, b.corners_px, equal_nan=True) and a.recovering == b.recovering, k
        agreed += a.accepted.any()
    assert fused.counts == plain.counts and fused.counts.recoveries == 1 and fused.counts.corrected > 0
    assert fused.counts.misplaced >= 1
    assert agreed > 10


def test_pnp_by_distance_and_attitude_aided_no_worse(world):
    cam, track, r, crop = world
    gate = track.gates[1]
    n = gate.normal_ned
    lateral = np.array([-n[1], n[0], 0.0])
    cam_yaw = math.atan2(cam.body_from_camera[1, 2], cam.body_from_camera[0, 2])
    from racer.geometry import matrix_from_euler

    rng = np.random.default_rng(2)
    b = cam.body_from_camera
    rows = {}
    for dist in (2.0, 5.0, 10.0):
        aided, plain = [], []
        for _ in range(8):
            pos_c = gate.center_ned_m - dist * n + rng.uniform(-0.2, 0.2) * dist * lateral + np.array([0, 0, rng.uniform(-0.3, 0.3)])
            rot_c = look_at(pos_c, gate.center_ned_m + rng.normal(0, 0.1, 3), rng.normal(0, 0.3))
            rot_b = rot_c @ b.T
            pos = pos_c - rot_b @ cam.camera_in_body_m
            roll, pitch, yaw = euler_from_matrix(rot_b)
            frame = r.render(CameraPose(rot_c, pos_c), BARE)
            if not frame.corners_in_front[gate.index].all():
                continue
            # corners as snake-gate measures them on a 360 px mask (about 1 px there, 2 px here),
            # of the silhouette the mask shows (not of the frame's near face)
            corners = frame.silhouette_px[gate.index] + rng.normal(0, 1.5, (8, 2))
            est_roll, est_pitch = roll + rng.normal(0, 0.005), pitch + rng.normal(0, 0.005)  # 0.3 deg
            m = solve(0.0, gate, cam, corners, np.ones(8, bool), est_roll, est_pitch, pos + rng.normal(0, 0.5, 3), yaw)
            aided.append(np.linalg.norm(m.position_ned_m - pos))
            plain.append(np.linalg.norm(m.plain_position_ned_m - pos))
            assert abs(m.yaw_rad - yaw) < 0.1
        assert len(aided) >= 6
        rows[dist] = (np.median(aided), np.median(plain))
    print("PnP position error, median m (attitude-aided, plain):", {d: tuple(round(x, 3) for x in v) for d, v in rows.items()})
    for dist, (a, p) in rows.items():
        assert a <= max(p, 0.01) * 1.05
        assert a < 0.04 * dist + 0.05
    with pytest.raises(GeometryError):
        solve(0.0, gate, cam, np.full((8, 2), np.nan), np.ones(8, bool), 0.0, 0.0, gate.center_ned_m - 5 * n, 0.0)


def side_views(world, gate):
    """The gate seen from 4 m before it and 1.5 m to either side (the frame's depth shows):
    (bare frame, body position, (roll, pitch, yaw)) for each."""
    cam, _, r, _ = world
    n = gate.normal_ned
    lateral = np.array([-n[1], n[0], 0.0])
    for side in (-1.5, 1.5):
        pos_c = gate.center_ned_m - 4.0 * n + side * lateral
        rot_c = look_at(pos_c, gate.center_ned_m, 0.0)
        rot_b = rot_c @ cam.body_from_camera.T
        yield r.render(CameraPose(rot_c, pos_c), BARE), pos_c - rot_b @ cam.camera_in_body_m, euler_from_matrix(rot_b)


def test_pnp_takes_a_face_mask_s_corners_as_the_near_face(world):
    """A network trained on format 5's masks marks the face's band: its corners are the near
    face's, and the silhouette rounds (which move silhouette corners onto the near face) must
    not run; from the side they would move them by the frame's depth."""
    cam, track, r, crop = world
    gate = track.gates[1]
    errors = {"face": [], "silhouette": []}
    for frame, pos, (roll, pitch, yaw) in side_views(world, gate):
        assert frame.corners_in_front[gate.index].all()
        for shows in errors:
            m = solve(0.0, gate, cam, frame.corners_px[gate.index], np.ones(8, bool), roll, pitch, pos, yaw, mask_shows=shows)
            errors[shows].append(np.linalg.norm(m.position_ned_m - pos))
    assert max(errors["face"]) < 0.02  # exact corners, exact pose
    assert min(errors["silhouette"]) > 3 * max(errors["face"]) + 0.02


def test_a_face_network_s_opening_is_solved_as_the_silhouette_s(world):
    """The shipped face-band GateNet marks the frame's inner sides seen through the opening:
    its outer corners are the near face's, its inner ones the silhouette's. The pipeline has
    the PnP move only those (PerceptionPipeline.silhouette_corners), which solves such corners
    exactly where moving none or all of them does not."""
    from racer.vision.pipeline import PerceptionPipeline

    class FaceNet:  # what the pipeline reads of a runtime here: its config
        config = GateNetConfig("face-test", 160, mask_shows="face")

    cam, track, r, crop = world
    gate = track.gates[1]
    pipeline = PerceptionPipeline(FaceNet(), cam)
    assert pipeline.silhouette_corners.tolist() == [False] * 4 + [True] * 4
    assert not replace(pipeline, face_opening_is_silhouette=False).silhouette_corners.any()
    errors = {"inner": [], "none": []}
    for frame, pos, (roll, pitch, yaw) in side_views(world, gate):
        seen = np.concatenate([frame.corners_px[gate.index][:4], frame.silhouette_px[gate.index][4:]])
        for name, which in (("inner", pipeline.silhouette_corners), ("none", np.zeros(8, bool))):
            m = solve(0.0, gate, cam, seen, np.ones(8, bool), roll, pitch, pos, yaw, mask_shows="face", silhouette_corners=which)
            errors[name].append(np.linalg.norm(m.position_ned_m - pos))
    assert max(errors["inner"]) < 0.02
    assert min(errors["none"]) > 3 * max(errors["inner"]) + 0.02


def test_the_pnp_leaves_out_one_wrong_corner_and_keeps_a_fix_that_fits(world):
    """A corner snake-gate put 25 px off (slid onto a board edge, a gate behind) pulls a fix
    from all 8 by up to two decimetres; left out, the other 7 fix the drone exactly, and the estimator
    still judges the fix by all 8's residual. Corners a little off all alike (noise) are all
    kept, and a fix from 5 corners keeps them all (the 4 left would fit a distant gate's blur)."""
    cam, track, r, crop = world
    gate = track.gates[1]
    rng = np.random.default_rng(3)
    for k, (frame, pos, (roll, pitch, yaw)) in enumerate(side_views(world, gate)):
        for wrong in (1 + k, 6 - k):
            seen = frame.corners_px[gate.index].copy()
            seen[wrong] += (25.0, -10.0)
            kept = solve(0.0, gate, cam, seen, np.ones(8, bool), roll, pitch, pos, yaw, mask_shows="face", drop_outlier=False)
            left = solve(0.0, gate, cam, seen, np.ones(8, bool), roll, pitch, pos, yaw, mask_shows="face")
            assert kept.dropped_corner is None and kept.corners_used == 8 and kept.residual_px > 6.0
            e_kept, e_left = np.linalg.norm(kept.position_ned_m - pos), np.linalg.norm(left.position_ned_m - pos)
            assert left.dropped_corner == wrong and left.corners_used == 7 and left.residual_px < 0.5
            assert left.judged_residual_px == pytest.approx(kept.residual_px) and kept.judged_residual_px == kept.residual_px
            assert e_kept > 0.02 and e_left < 0.005
            assert math.isnan(left.mount_yaw_rad)  # plain PnP solved with the wrong corner in
        five = np.arange(8) < 4
        five[wrong] = True  # the outer four and the wrong inner one
        m = solve(0.0, gate, cam, seen, five, roll, pitch, pos, yaw, mask_shows="face")
        assert wrong >= 4 and m.dropped_corner is None and m.corners_used == 5 and m.residual_px > 6.0
        noisy = frame.corners_px[gate.index] + rng.normal(0.0, 8.0, (8, 2))
        m = solve(0.0, gate, cam, noisy, np.ones(8, bool), roll, pitch, pos, yaw, mask_shows="face")
        assert m.residual_px > 6.0 and m.dropped_corner is None and m.corners_used == 8


def test_prior_projection_matches_the_renderer(world):
    cam, track, r, crop = world
    gate = track.gates[3]
    rot_b, pos_b = np.eye(3), gate.center_ned_m - 6.0 * gate.normal_ned
    from racer.geometry import matrix_from_euler

    cam_yaw = math.atan2(cam.body_from_camera[1, 2], cam.body_from_camera[0, 2])
    rot_b = matrix_from_euler(0.0, -0.3, gate.yaw_rad - cam_yaw)
    rot_c, pos_c = cam.world_from_camera(rot_b, pos_b)
    frame = r.render(CameraPose(rot_c, pos_c), BARE)
    uv, front = project_gate(gate, cam, rot_c, pos_c)
    assert front.all() and np.allclose(uv, frame.corners_px[gate.index])


REAL_GATES = Path(__file__).resolve().parents[2] / "shared" / "eval" / "real-gates"


@pytest.mark.skipif(not REAL_GATES.is_dir(), reason="../shared/eval/real-gates is not here")
def test_snake_gate_inner_corners_on_real_gate_masks():
    from racer.vision.real_corners import evaluate_real_corners

    r = evaluate_real_corners(REAL_GATES).to_dict()
    print("snake-gate inner corners on the real-gate masks:", r)  # reported, not tuned for
    assert r["images"] == 50 and r["matched"] >= 40
    assert r["median_px"] < 5.0


def test_real_corner_labels_bad_file_is_a_clear_error(tmp_path):
    from racer.errors import RacerError
    from racer.vision.real_corners import read_corner_labels

    (tmp_path / "corners.csv").write_text("img_1.png,1,2,3\n")
    with pytest.raises(RacerError, match="line 1: expected an image name and 8 numbers"):
        read_corner_labels(tmp_path)
    with pytest.raises(RacerError, match="no corners.csv"):
        read_corner_labels(tmp_path / "nowhere")


def test_pnp_on_collinear_corners_fails_cleanly(world):
    # outer TL, outer BR, inner TL, inner BR all lie on one diagonal of the gate: OpenCV's
    # solver raises for such a set (seen in flight); racer must not
    cam, track, r, crop = world
    gate = track.gates[1]
    n = gate.normal_ned
    pos = gate.center_ned_m - 5.0 * n
    rot_c = look_at(pos, gate.center_ned_m, 0.0)
    frame = r.render(CameraPose(rot_c, pos), BARE)
    use = np.zeros(8, bool)
    use[[0, 2, 4, 6]] = True
    rot_b = rot_c @ cam.body_from_camera.T
    roll, pitch, yaw = euler_from_matrix(rot_b)
    try:
        m = solve(0.0, gate, cam, frame.corners_px[gate.index], use, roll, pitch, pos - rot_b @ cam.camera_in_body_m, yaw)
    except GeometryError:
        return
    assert m.plain_position_ned_m is None and np.isfinite(m.position_ned_m).all()


def test_the_pipeline_for_a_map_follows_what_the_map_declares(world):
    """An exact map: the 2 s recovery and the held yaw; gates declared off: the 0.1 s
    recovery; gates declared turned: that too, and the yaw left free."""
    from dataclasses import replace

    from racer.vision.pipeline import PerceptionPipeline

    cam, track, _r, _crop = world

    class Net:
        config = GateNetConfig("face-test", 160, mask_shows="face")

    got = {}
    for name, t in (("exact", track), ("off", replace(track, gate_position_error_m=3.0)), ("turned", replace(track, gate_yaw_error_deg=20.0))):
        p = PerceptionPipeline.for_map(Net(), cam, t, mask_px=2)
        got[name] = (p.prior.recovery_s, p.hold_yaw_without_corrected, p.solve_without_corrected, p.mask_px)
    assert got == {"exact": (2.0, True, True, 2), "off": (pytest.approx(0.1), True, True, 2), "turned": (pytest.approx(0.1), False, True, 2)}


def test_a_turned_gate_s_fix_follows_the_map_s_frame_only_with_the_yaw_free(world):
    """A believed gate turned 20 deg against the true one: the pose that agrees with the map is
    the drone turned about the gate by as much, heading included (what the fixes of all 8
    corners say). On the 4 accepted corners with the gyroscope's yaw held, the fix keeps the
    heading and lands 3 m from that pose; with the yaw free (the pipeline's choice for a map
    declaring gate yaw errors, so that its fixes agree with each other) it turns most of the way."""
    from dataclasses import replace

    from racer.geometry import rot_z

    cam, track, r, crop = world
    true_gate = track.gates[1]
    n = true_gate.normal_ned
    lateral = np.array([-n[1], n[0], 0.0])
    pos_c = true_gate.center_ned_m - 8.0 * n + 1.0 * lateral
    rot_c = look_at(pos_c, true_gate.center_ned_m, 0.0)
    rot_b = rot_c @ cam.body_from_camera.T
    pos = pos_c - rot_b @ cam.camera_in_body_m
    roll, pitch, yaw = euler_from_matrix(rot_b)
    seen = r.render(CameraPose(rot_c, pos_c), BARE).silhouette_px[true_gate.index]
    turn = math.radians(20.0)
    believed = replace(true_gate, world_from_gate=rot_z(turn) @ true_gate.world_from_gate)
    c = true_gate.center_ned_m
    agreed = c + rot_z(turn) @ (pos - c)  # the drone where the believed gate's frame puts it
    accepted = np.array([True, False, False, True, True, False, False, True])
    held = solve(0.0, believed, cam, seen, accepted, roll, pitch, pos, yaw, hold_yaw=True)
    free = solve(0.0, believed, cam, seen, accepted, roll, pitch, pos, yaw)
    off_m = {k: np.linalg.norm(m.position_ned_m[:2] - agreed[:2]) for k, m in (("held", held), ("free", free))}
    turned_deg = {k: math.degrees(math.remainder(m.yaw_rad - yaw, 2 * math.pi)) for k, m in (("held", held), ("free", free))}
    print("from the map's pose, m:", off_m, "turned, deg:", turned_deg)
    assert abs(turned_deg["held"]) < 1.0 and off_m["held"] > 2.0
    assert 8.0 < turned_deg["free"] < 25.0 and off_m["free"] < off_m["held"] - 1.0


def test_without_the_prior_s_drawn_corners_the_held_yaw_finds_the_drone(world, monkeypatch):
    """A believed gate 3 m aside: the gate-prior draws the corners it rejected in the wrong
    estimate's perspective. PnP on them confirms the wrong estimate; on the accepted corners
    alone with the gyroscope's yaw held (hold_yaw) it finds the drone. The pipeline solves so
    where the prior drew corners and 3 or more accepted ones remain (hold_yaw_without_corrected)."""
    from racer.vision.pipeline import PerceptionPipeline, PriorResult
    cam, track, r, crop = world
    gate = track.gates[1]
    n = gate.normal_ned
    lateral = np.array([-n[1], n[0], 0.0])
    pos_c = gate.center_ned_m - 8.0 * n + 2.0 * lateral
    rot_c = look_at(pos_c, gate.center_ned_m + 1.5 * lateral, 0.0)
    rot_b = rot_c @ cam.body_from_camera.T
    pos = pos_c - rot_b @ cam.camera_in_body_m
    roll, pitch, yaw = euler_from_matrix(rot_b)
    frame = r.render(CameraPose(rot_c, pos_c), BARE)
    seen = frame.silhouette_px[gate.index]
    wrong_c = pos_c + 3.0 * lateral  # the estimate, carrying the believed gate's 3 m
    drawn, _ = project_gate(gate, cam, rot_c, wrong_c)
    accepted = np.array([True, False, False, True, True, False, False, True])  # the near side's 4
    corners = np.where(accepted[:, None], seen, drawn)
    both = solve(0.0, gate, cam, corners, np.ones(8, bool), roll, pitch, wrong_c - rot_b @ cam.camera_in_body_m, yaw)
    held = solve(0.0, gate, cam, corners, accepted, roll, pitch, wrong_c - rot_b @ cam.camera_in_body_m, yaw, hold_yaw=True)

    print("position error, m: held", np.linalg.norm(held.position_ned_m - pos), "with the drawn corners", np.linalg.norm(both.position_ned_m - pos))
    assert np.linalg.norm(held.position_ned_m - pos) < 0.3 and abs(held.yaw_rad - yaw) < math.radians(1)
    assert np.linalg.norm(both.position_ned_m - pos) > 3 * np.linalg.norm(held.position_ned_m - pos) + 0.3

    class FaceNet:
        config = GateNetConfig("face-test", 160, mask_shows="face")

    class FixedPrior:  # the prior's verdict on this frame, as above
        def step_in_image(self, *_a):
            return PriorResult(corners, np.ones(8, bool), sum(1 << i for i in range(8) if accepted[i]), sum(1 << i for i in range(8) if not accepted[i]), False)

    calls = []

    def spy(*a, **k):
        calls.append((a[4].copy(), k.get("hold_yaw", False)))
        return held
    monkeypatch.setattr("racer.vision.pipeline.solve", spy)
    for without, hold, want in ((True, True, (accepted, True)), (True, False, (accepted, False)), (False, True, (np.ones(8, bool), False))):
        p = PerceptionPipeline(FaceNet(), cam, prior=FixedPrior(), solve_without_corrected=without, hold_yaw_without_corrected=hold)
        calls.clear()
        res = p.process_mask(mask_360(frame), 0.0, gate, (roll, pitch, yaw), pos)
        assert res.measurement is held and len(calls) == 1
        assert np.array_equal(calls[0][0], want[0]) and calls[0][1] == want[1]
