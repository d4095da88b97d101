"""The camera set: calibration files, the fisheye model and frame timing."""

import math

import numpy as np
import pytest
import yaml

from racer.camera import CALIB_DIR, FrameClock, FrameTiming, load_camera_set
from racer.errors import ConfigError


@pytest.fixture(scope="module")
def cams():
    return load_camera_set()


def test_shipped_set_has_four_cameras_at_plus_minus_30_deg_tilted_up(cams):
    assert len(cams.cameras) == 4
    for c in cams.cameras:
        assert (c.width_px, c.height_px) == (1200, 720)
        axis = c.body_from_camera[:, 2]  # optical axis in the body frame (FRD)
        yaw = math.degrees(math.atan2(axis[1], axis[0]))
        up = math.degrees(math.asin(-axis[2]))
        assert abs(abs(yaw) - 30) < 1e-6
        assert up == pytest.approx(30.0)
        assert np.allclose(c.body_from_camera.T @ c.body_from_camera, np.eye(3))
    assert cams.active("right").name == "right_centre"
    assert cams.timing.rate_hz == 60.0


def test_projection_round_trip_over_the_whole_image(cams):
    cam = cams.active("left")
    u, v = np.meshgrid(np.linspace(0, 1199, 41), np.linspace(0, 719, 25))
    uv = np.stack([u.ravel(), v.ravel()], axis=1)
    rays = cam.unproject(uv)
    assert np.allclose(np.linalg.norm(rays, axis=1), 1.0)
    back, imaged = cam.project(rays * 7.0)
    assert imaged.all()
    assert np.abs(back - uv).max() < 1e-6


def test_fisheye_sees_about_115_deg_across(cams):
    cam = cams.cameras[0]
    rays = cam.unproject(np.array([[0.0, cam.cy_px], [cam.width_px - 1.0, cam.cy_px]]))
    fov = math.degrees(math.acos(float(rays[0] @ rays[1])))
    assert 105 < fov < 125
    # straight lines bend: the midpoint of a projected off-axis segment is off the chord
    seg = np.array([[-3.0, -1.5, 2.0], [3.0, -1.5, 2.0], [0.0, -1.5, 2.0]])
    uv, _ = cam.project(seg)
    assert abs(uv[2, 1] - (uv[0, 1] + uv[1, 1]) / 2) > 20


def test_bad_calibration_is_one_clear_line(tmp_path):
    good = yaml.safe_load(CALIB_DIR.joinpath("racer_ai.yaml").read_text())
    bad = dict(good)
    bad["cameras"] = [dict(good["cameras"][0])]
    bad["cameras"][0]["calibration"] = dict(good["average_calibration"], camera_matrix=[-1, 0, 1, 0, 1, 1, 0, 0, 1])
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(bad))
    with pytest.raises(ConfigError) as e:
        load_camera_set(p)
    msg = str(e.value)
    assert str(p) in msg and "camera_matrix" in msg and "\n" not in msg
    bad = dict(good, shutter="rolling")
    p.write_text(yaml.safe_dump(bad))
    with pytest.raises(ConfigError, match="shutter"):
        load_camera_set(p)
    with pytest.raises(ConfigError, match="file not found"):
        load_camera_set(tmp_path / "missing.yaml")


def test_frame_clock_delays_and_drops_are_seeded():
    timing = FrameTiming(60.0, 0.004, 0.03, 0.02, 0.25)
    a = [FrameClock(timing, seed=5).next_frame() for _ in range(1)]
    clock, again = FrameClock(timing, seed=5), FrameClock(timing, seed=5)
    frames = [clock.next_frame() for _ in range(400)]
    assert frames == [again.next_frame() for _ in range(400)]
    assert a[0] == frames[0]
    times = [f[1] for f in frames]
    assert np.allclose(np.diff(times), 1 / 60)
    delays = np.array([f[2] - f[1] for f in frames if f[2] is not None])
    dropped = sum(f[2] is None for f in frames)
    assert 0.03 <= delays.min() and delays.max() <= 0.05
    assert 60 < dropped < 140


def test_rust_fisheye_agrees_with_the_numpy_model(cams):
    from racer._native import normalize_fisheye, project_fisheye

    cam = cams.active("right")
    pts = np.array([[0.0, 0.0, 3.0], [1.5, -0.7, 2.0], [-2.5, 1.1, 1.2], [0.3, 0.2, -1.0]])
    uv_np, _ = cam.project(pts)
    uv_rs, front = project_fisheye(pts, cam.lens)
    assert front.tolist() == [True, True, True, False]
    assert np.allclose(uv_rs[:3], uv_np[:3], atol=1e-9) and np.isnan(uv_rs[3]).all()
    norm = normalize_fisheye(uv_rs[:3], cam.lens)
    assert np.allclose(norm, pts[:3, :2] / pts[:3, 2:], atol=1e-9)
