"""The renderer against per-pixel ray casting: masks, depth order, clipping, corners."""

import math

import numpy as np
import pytest

from racer._native import project_quads
from racer.camera import load_camera_set
from racer.errors import ParameterError
from racer.geometry import matrix_from_euler
from racer.sim.render import CameraPose, Effects, Renderer
from racer.sim.scenery import ENVIRONMENTS, QuadKind, build_scene, environment
from racer.track import load_track

BARE = Effects(blur=False, noise=False, vignette=False)


@pytest.fixture(scope="module")
def cam():
    return load_camera_set().active("right")


@pytest.fixture(scope="module")
def austin_scene():
    return build_scene(load_track("austin"), environment("washington_hall"), seed=4, pillars=0)


@pytest.fixture(scope="module")
def real_scene():
    """The textured look: the AIRR artwork on the faces, number signs, textured floor and walls."""
    return build_scene(load_track("austin"), environment("washington_hall"), seed=4, pillars=0, look="real")


@pytest.fixture(scope="module")
def real4_scene():
    """The real look as data-set format 4 drew it: solid gate sides, in the mask."""
    return build_scene(load_track("austin"), environment("washington_hall"), seed=4, pillars=0, look="real", real_version=4)


def raycast_mask(cam, scene, rot_wc, pos):
    """Ground truth by ray casting every pixel against every gate-frame and occluder quad:
    a pixel is gate if the nearest solid it sees is a gate frame."""
    rays = cam.pixel_rays.reshape(-1, 3).astype(float) @ rot_wc.T
    best = np.full(len(rays), np.inf)
    is_gate = np.zeros(len(rays), dtype=bool)
    for obj in scene.objects:
        for v, kind, one_sided in zip(obj.verts, obj.kind, obj.one_sided):
            if kind not in (QuadKind.GATE_FRAME, QuadKind.OCCLUDER):
                continue
            n = np.cross(v[1] - v[0], v[3] - v[0])
            if one_sided and n @ (pos - v[0]) <= 0:
                continue  # seen from behind: a one-sided quad (a gate's face) is not there
            # only rays inside the cone around the quad can hit it (skipped when the camera is
            # close enough for the cone to be meaningless)
            d = v - pos
            dist = np.linalg.norm(d, axis=1)
            if dist.min() > 0.5:
                axis = d.sum(axis=0) / np.linalg.norm(d.sum(axis=0))
                cos_max = min(float((d @ axis / dist).min()), 1.0)
                cand = np.flatnonzero(rays @ axis >= cos_max - 1e-3)
            else:
                cand = np.arange(len(rays))
            if len(cand) == 0:
                continue
            r = rays[cand]
            denom = r @ n
            with np.errstate(divide="ignore", invalid="ignore"):
                t_c = ((v[0] - pos) @ n) / denom
            t = np.full(len(rays), np.inf)
            t[cand] = t_c
            ok = (t > 0.05) & (t < best)
            if not ok.any():
                continue
            hit = pos + t[ok, None] * rays[ok]
            inside = np.ones(ok.sum(), dtype=bool)
            for k in range(4):
                a, b = v[k], v[(k + 1) % 4]
                inside &= (np.cross(b - a, hit - a) @ n) >= 0
            sel = np.flatnonzero(ok)[inside]
            best[sel] = t[sel]
            is_gate[sel] = kind == QuadKind.GATE_FRAME
    return is_gate.reshape(cam.height_px, cam.width_px)


def iou(a, b):
    return np.count_nonzero(a & b) / max(np.count_nonzero(a | b), 1)


def pose_before(gate, distance, side=0.0, up=0.0, roll_deg=0.0, yaw_off_deg=0.0, cam=None):
    n = gate.normal_ned
    lateral = np.array([-n[1], n[0], 0.0])
    pos = gate.center_ned_m - distance * n + side * lateral + np.array([0, 0, -up])
    cam_yaw = math.atan2(cam.body_from_camera[1, 2], cam.body_from_camera[0, 2])
    rot_b = matrix_from_euler(math.radians(roll_deg), math.radians(-20), gate.yaw_rad - cam_yaw + math.radians(yaw_off_deg))
    return cam.world_from_camera(rot_b, pos)


@pytest.mark.parametrize(
    "distance, side, up, roll, yaw_off",
    [
        (5.0, 0.0, 0.0, 0.0, 0.0),  # straight on, gates behind it in view
        (3.0, 1.5, 0.5, 60.0, 10.0),  # banked 60 deg, off the centre line
        (0.4, 0.3, 0.0, 0.0, 0.0),  # inside the frame's reach: quads cut by the near plane
        (12.0, -4.0, -0.5, -30.0, -20.0),  # far, shallow angle, several gates in view
    ],
)
@pytest.mark.parametrize("look", ["flat", "real4", "real"])
def test_mask_matches_ray_casting(cam, austin_scene, real4_scene, real_scene, distance, side, up, roll, yaw_off, look):
    # textures and number signs (and from format 5 the truss sides, board backs and markers): the mask stays exact
    scene = {"flat": austin_scene, "real4": real4_scene, "real": real_scene}[look]
    gate = scene.gates[2]
    rot, pos = pose_before(gate, distance, side, up, roll, yaw_off, cam)
    frame = Renderer(cam, scene).render(CameraPose(rot, pos), Effects(exposure=1.8))
    truth = raycast_mask(cam, scene, rot, pos)
    assert truth.sum() > 2000
    assert iou(frame.mask > 0, truth) >= 0.995


def test_textured_faces_show_the_artwork_where_the_model_puts_it(cam, real_scene, real4_scene, austin_scene):
    gate = real_scene.gates[2]
    rot, pos = pose_before(gate, 4.0, 0.0, 0.0, 0.0, 0.0, cam)
    frame = Renderer(cam, real_scene).render(CameraPose(rot, pos), BARE)
    flat = Renderer(cam, austin_scene).render(CameraPose(rot, pos), BARE)
    real4 = Renderer(cam, real4_scene).render(CameraPose(rot, pos), BARE)
    assert np.array_equal(real4.gate_ids == 3, flat.gate_ids == 3)  # this gate's pixels: the same under either look
    # from format 5 the sides are truss: the mask is the face's band, inside the silhouette
    face, silhouette = frame.gate_ids == 3, flat.gate_ids == 3
    assert not (face & ~silhouette).any() and 0.8 * silhouette.sum() < face.sum() < 0.95 * silhouette.sum()  # here the inner sides are 10 %
    assert np.array_equal(frame.silhouette_px[2], frame.corners_px[2])
    o, i = gate.outer_size_m / 2, gate.inner_size_m / 2
    cell = (o - i) / 3

    def pixel(y_m, z_m):
        p_gate = np.array([-gate.depth_m / 2, y_m, z_m])
        uv, _ = cam.project((p_gate @ gate.world_from_gate.T + gate.center_ned_m - pos) @ rot)
        u, v = np.round(uv[0]).astype(int)
        return frame.image[v, u].astype(int)

    # the outermost top-left checker square is printed white, the one beside it is the board's
    # navy (from the real look's version 6: a dark grey leaning blue, as the real boards are)
    white, navy = pixel(-o + cell / 2, -o + cell / 2), pixel(-o + 1.5 * cell, -o + cell / 2)
    assert white.min() > 150 and navy.max() < white.min() - 60 and navy[0] + 10 < navy[2] < 1.9 * navy[0]
    # the middle of the left bar, between the panels' marks, is the panel's lighter blue
    side = pixel(-(o + i) / 2 + cell, 0.05)
    assert side[2] > side[0] + 40 and side[2] > navy[2] + 20
    # version 5 printed the board the environment's saturated blue
    real5 = build_scene(load_track("austin"), environment("washington_hall"), seed=4, pillars=0, look="real", real_version=5)
    frame = Renderer(cam, real5).render(CameraPose(rot, pos), BARE)
    blue = pixel(-o + 1.5 * cell, -o + cell / 2)
    assert blue[2] > blue[0] + 40 and blue[2] > 2.5 * blue[0]


def test_a_white_balance_casts_the_colours_and_moves_no_label(cam, real_scene):
    from dataclasses import replace

    rot, pos = pose_before(real_scene.gates[2], 5.0, 0.3, 0.0, 0.1, 0.0, cam)
    renderer = Renderer(cam, real_scene)
    plain = renderer.render(CameraPose(rot, pos), BARE)
    cast = renderer.render(CameraPose(rot, pos), replace(BARE, white_balance=(0.8, 1.0, 1.25)))
    assert np.array_equal(plain.gate_ids, cast.gate_ids) and np.array_equal(plain.corners_px, cast.corners_px)
    mid = (plain.image.max(axis=2) < 180) & (plain.image.min(axis=2) > 30)  # neither clipped nor lost in rounding
    p, c = plain.image[mid].astype(float), cast.image[mid].astype(float)
    assert mid.sum() > 10_000
    assert np.median(c[:, 0] / p[:, 0]) == pytest.approx(0.8, abs=0.02)
    assert np.median(c[:, 1] / p[:, 1]) == pytest.approx(1.0, abs=0.02)
    assert np.median(c[:, 2] / p[:, 2]) == pytest.approx(1.25, abs=0.02)


def test_the_print_follows_its_parameters():
    from racer.sim.artwork import GateArt, gate_face

    ratio = 2.4 / 3.3
    printed = gate_face(GateArt(), ratio, 256)
    plain = gate_face(GateArt(checker_alpha=0.0, logo_alpha=0.0, panel_alpha=0.0, gradient=0.0), ratio, 256)
    no_logo = gate_face(GateArt(logo=""), ratio, 256)
    assert no_logo[logo_box := np.s_[5:30, 100:156]].min(axis=2).max() < 100 and no_logo[:12, :12].max() > 200
    corner, logo_box = np.s_[:12, :12], np.s_[5:30, 100:156]
    assert printed[corner].max() > 200 and printed[logo_box].min(axis=2).max() > 200  # white checkers and letters
    assert plain[corner].max() < 200 and plain[logo_box].min(axis=2).max() < 100  # board only
    assert np.ptp(plain.reshape(-1, 3), axis=0).max() <= 1  # one colour


def test_formats_6_and_7_randomise_the_board_the_print_and_the_halls_as_documented():
    from racer.sim.scenery import randomized, randomized_art

    env = environment("expo_bright")
    rng = np.random.default_rng(0)
    drawn = [randomized_art(env, rng, navy=True, plain=True) for _ in range(2000)]
    plain = np.mean([d.art.checker_alpha == d.art.logo_alpha == d.art.panel_alpha == 0.0 for d in drawn])
    dark = np.array([d.board_dark for d in drawn])
    assert 0.12 < plain < 0.18  # format 7: the board alone in about one block of seven
    assert 0.0 <= dark.min() and dark.max() <= 1.0 and 0.75 < np.mean(dark >= 0.6) < 0.85  # mostly the real navy

    def spread(c, base):  # how far apart the channels' scales are
        r = np.asarray(c, float) / np.asarray(base, float)
        return r.max() / r.min()

    grey = [randomized(env, np.random.default_rng(k), grey=True) for k in range(300)]
    per_channel = [randomized(env, np.random.default_rng(k)) for k in range(300)]
    limit = (1 + 0.35 / 3) / (1 - 0.35 / 3) * 1.02  # +-12 % per channel, and the bytes' rounding
    assert max(spread(v.wall, env.wall) for v in grey) < limit and max(spread(v.floor, env.floor) for v in grey) < limit
    assert np.mean([spread(v.wall, env.wall) > limit for v in per_channel]) > 0.3  # format 5 drew pink and mint


def test_textured_fill_refuses_bad_tables(cam):
    from racer._native import fill_textured

    img = np.zeros((4, 4, 3), np.uint8)
    pts = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 3.0]])
    starts = np.array([0, 3], np.int64)
    args = dict(texture=np.array([0], np.int64), homography=np.zeros((1, 9), np.float32), tint=np.ones((1, 3), np.float32),
                repeat=np.array([False]), cutout=np.array([False]), flat=np.zeros((1, 3), np.uint8), textures=[[np.zeros((2, 2, 3), np.uint8)]],
                rays=np.zeros((4, 4, 3), np.float32))
    fill_textured(img, pts, starts, *args.values())
    with pytest.raises(ParameterError, match="names texture 0, there are 0"):
        fill_textured(img, pts, starts, *{**args, "textures": []}.values())
    with pytest.raises(ParameterError, match="rays must be"):
        fill_textured(img, pts, starts, *{**args, "rays": np.zeros((2, 2, 3), np.float32)}.values())
    with pytest.raises(ParameterError, match="homography must be"):
        fill_textured(img, pts, starts, *{**args, "homography": np.zeros((1, 8), np.float32)}.values())


def test_gate_behind_camera_is_not_drawn(cam, austin_scene):
    gate = austin_scene.gates[0]
    rot, pos = pose_before(gate, -2.0, 0.0, 0.0, 0.0, 0.0, cam)  # past the gate, looking on
    frame = Renderer(cam, austin_scene).render(CameraPose(rot, pos), BARE)
    assert not frame.corners_visible[0].any()
    assert not frame.corners_in_front[0].any()
    truth = raycast_mask(cam, austin_scene, rot, pos)
    assert iou(frame.mask > 0, truth) >= 0.99 or (truth.sum() == 0 and frame.mask.sum() == 0)


def test_corners_match_projection_and_hidden_corners_are_flagged(cam, austin_scene):
    gate = austin_scene.gates[2]
    rot, pos = pose_before(gate, 5.0, 0.0, 0.0, 0.0, 0.0, cam)
    frame = Renderer(cam, austin_scene).render(CameraPose(rot, pos), BARE)
    assert frame.corners_visible[2].all()
    # outer corners lie outside the inner ones, in the fixed order TL TR BR BL
    outer, inner = frame.corners_px[2, :4], frame.corners_px[2, 4:]
    assert outer[0, 0] < inner[0, 0] and outer[0, 1] < inner[0, 1]
    assert outer[2, 0] > inner[2, 0] and outer[2, 1] > inner[2, 1]
    assert outer[1, 0] > outer[0, 0] and outer[3, 1] > outer[0, 1]
    # a gate seen through the opening of a nearer one may be partly hidden by the nearer frame
    ids = frame.gate_ids
    for g in range(len(austin_scene.gates)):
        for c in np.flatnonzero(frame.corners_visible[g]):
            u, v = np.round(frame.corners_px[g, c]).astype(int)
            assert (ids[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2] == g + 1).any()


def test_quads_project_through_the_lens_and_clip_at_the_near_plane(cam):
    from racer.sim.render import MAX_SEGMENT_PX, NEAR_M, NEAR_PIECES

    ahead = np.array([[-1.0, -1.0, 6.0], [1.0, -1.0, 6.0], [1.0, 1.0, 6.0], [-1.0, 1.0, 6.0]])
    through = np.array([[-1.0, 0.3, -1.0], [1.0, 0.3, -1.0], [1.0, 0.3, 1.0], [-1.0, 0.3, 1.0]])
    behind = ahead - [0, 0, 10.0]
    limit = (cam.width_px - 0.5, cam.height_px - 0.5)
    pts, starts = project_quads(np.stack([ahead, through, behind]), cam.lens, NEAR_M, MAX_SEGMENT_PX, NEAR_PIECES, limit)
    n = np.diff(starts)
    # ahead: its corners where the lens puts them, every edge cut into the same power of two
    assert n[0] % 4 == 0 and (n[0] // 4) & (n[0] // 4 - 1) == 0
    corners_px, _ = cam.project(ahead)
    np.testing.assert_allclose(pts[starts[0] : starts[1] : n[0] // 4], corners_px, atol=1e-9)
    # through the near plane: clipped to the part in front (4 corners padded to 5), 64 pieces an edge
    assert n[1] == 5 * NEAR_PIECES and np.isfinite(pts[starts[1] : starts[2]]).all()
    assert n[2] == 0
    with pytest.raises(ParameterError):
        project_quads(np.zeros((1, 3, 3)), cam.lens, NEAR_M, MAX_SEGMENT_PX, NEAR_PIECES, limit)


def test_effects_change_the_image_not_the_mask(cam, austin_scene):
    gate = austin_scene.gates[1]
    rot, pos = pose_before(gate, 4.0, 0.5, 0.0, 10.0, 0.0, cam)
    r = Renderer(cam, austin_scene, seed=1)
    pose = CameraPose(rot, pos, velocity_ned_mps=np.array([10.0, 0, 0]), rate_camera_radps=np.array([0.0, 3.0, 0.0]))
    bare = r.render(pose, BARE)
    full = r.render(pose, Effects(exposure=2.2))
    lens = r.render(pose, Effects(exposure=2.2, bloom=1.5, chromatic_px=2.5))
    assert full.blur_px > 5
    assert np.array_equal(bare.mask, full.mask) and np.array_equal(bare.mask, lens.mask)
    assert np.array_equal(full.corners_px, lens.corners_px, equal_nan=True)
    assert lens.image.astype(int).sum() > full.image.astype(int).sum()  # the glow adds light
    # the fringe: red and blue no longer line up at the image's edge
    edge = np.s_[:, :80]
    assert np.abs(lens.image[edge][..., 0].astype(int) - full.image[edge][..., 0]).mean() > 0.5
    assert full.image.mean() > 1.3 * bare.image.mean()  # over-exposed
    assert (full.image >= 200).mean() > (bare.image >= 200).mean() + 0.1
    assert np.abs(full.image.astype(int) - bare.image).mean() > 5


@pytest.mark.parametrize("look", ["flat", "real"])
def test_the_image_alone_is_the_labelled_frames_image(cam, austin_scene, real_scene, look):
    """A flight reads `render_image` (no id buffer, no corners); it must be the pixels `render`
    gives, noise included, frame after frame (the noise stream advances the same)."""
    scene = austin_scene if look == "flat" else real_scene
    gate = scene.gates[2]
    a, b = Renderer(cam, scene, seed=7), Renderer(cam, scene, seed=7)
    effects = Effects(exposure=1.3, bloom=0.8, chromatic_px=1.5)
    for k in range(3):
        rot, pos = pose_before(gate, 3.0 + k, 0.3 * k, 0.0, 8.0, 0.0, cam)
        pose = CameraPose(rot, pos, velocity_ned_mps=np.array([6.0, 1.0, 0]), rate_camera_radps=np.array([0.5, 2.0, 0.0]))
        frame, image = a.render(pose, effects), b.render_image(pose, effects)
        assert frame.gate_ids.any() and image.shape == frame.image.shape
        assert np.array_equal(image, frame.image)


def test_nine_environments_split_train_val_test():
    splits = [e.split for e in ENVIRONMENTS]
    assert len(ENVIRONMENTS) >= 7
    assert splits.count("test") >= 2 and splits.count("val") >= 1
    assert len({e.name for e in ENVIRONMENTS}) == len(ENVIRONMENTS)
    assert all(e.distractors > 0 for e in ENVIRONMENTS)


def test_line_blur_is_repeated_halving_with_the_uncovered_strips_kept():
    """render._line_blur against its definition: each pass averages every pixel with the one
    the shift brings onto it (rounded as OpenCV rounds, half to even); pixels the shift
    uncovers stay as they are."""
    import math

    from racer.sim.render import _line_blur

    def reference(img: np.ndarray, direction: np.ndarray, length_px: float) -> np.ndarray:
        out = img.astype(np.int64)
        passes = max(1, math.ceil(math.log2(length_px)))
        h, w = img.shape[:2]
        for k in range(passes):
            dx, dy = (int(round(c * length_px / 2**passes * 2**k)) for c in direction)
            shifted = out.copy()
            if abs(dx) < w and abs(dy) < h:
                shifted[max(dy, 0): h + min(dy, 0), max(dx, 0): w + min(dx, 0)] = out[max(-dy, 0): h - max(dy, 0), max(-dx, 0): w - max(dx, 0)]
            out = np.round((out + shifted) / 2.0).astype(np.int64)  # numpy rounds half to even too
        return out.astype(np.uint8)

    rng = np.random.default_rng(7)
    for k in range(60):
        h, w = int(rng.integers(1, 40)), int(rng.integers(1, 40))
        img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        ang = rng.uniform(0, 2 * np.pi)
        d, length = np.array([np.cos(ang), np.sin(ang)]), float(rng.uniform(1.5, 60))
        got = img.copy()
        _line_blur(got, d, length)
        np.testing.assert_array_equal(got, reference(img, d, length), err_msg=f"case {k}")
