"""Sources behind the ports besides the simulator: a real camera through OpenCV (here a video
file), frames from a folder, and a flight log replayed through the onboard program."""

import cv2
import numpy as np
import pytest

from racer.camera import load_camera_set
from racer.control.tuning import load_tuning
from racer.estimation.params import EstimatorParams
from racer.flight.lockstep import run_lockstep
from racer.flight.log import McapFlightLog
from racer.flight.logread import read_topics
from racer.flight.onboard import OnboardProgram
from racer.flight.sources import CameraError, LogReplay, OpenCVCamera, StreamSource, frames_from_folder
from racer.sim.scenery import environment
from racer.simflight import fly_sim
from racer.track import load_track
from racer.vision.pipeline import PerceptionPipeline
from racer.vision.runtime import GateNetRuntime


def test_an_opencv_camera_delivers_rgb_frames_stamped_on_the_flight_clock(tmp_path):
    path = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (160, 120))
    for k in range(12):
        img = np.zeros((120, 160, 3), np.uint8)
        img[:, :, 2] = 200  # red in OpenCV's BGR
        img[:, : 10 * k] = 0
        w.write(img)
    w.release()
    cam = OpenCVCamera(str(path), name="right_centre", delay_s=0.03)
    frames = []
    for _ in range(40):
        f = cam.read(0.5)
        if f is None and cam.ended:
            break
        if f is not None:
            frames.append(f)
    cam.close()
    assert 1 <= len(frames) and len(frames) + cam.skipped == 12
    f = frames[0]
    assert f.image.shape == (120, 160, 3) and f.image[:, -1, 0].mean() > 150 and f.image[:, -1, 2].mean() < 50  # RGB now
    assert f.t_arrival_s - f.t_exposure_s == pytest.approx(0.03) and f.camera == "right_centre"
    assert all(a.t_arrival_s <= b.t_arrival_s for a, b in zip(frames, frames[1:]))


def test_a_camera_that_cannot_open_is_a_clear_error(tmp_path):
    with pytest.raises(CameraError, match="cannot open"):
        OpenCVCamera(str(tmp_path / "no-such-device"))


def test_frames_from_a_folder_come_at_the_set_rate_and_delay(tmp_path):
    for k in range(3):
        cv2.imwrite(str(tmp_path / f"{k:03d}.png"), np.full((20, 30, 3), 40 * k, np.uint8))
    src = StreamSource(np.zeros((0, 7)), None, frames_from_folder(tmp_path, rate_hz=10, delay_s=0.02))
    src.advance_to(0.05)
    assert src.camera.read(0.0).image.mean() == 0
    src.advance_to(0.25)
    f = src.camera.read(0.0)
    assert f.index == 2 and f.image.mean() == 80 and src.camera.skipped == 1 and f.t_arrival_s == pytest.approx(0.22)


@pytest.mark.slow
def test_a_logged_flight_replays_through_the_onboard_program_to_the_same_estimate(tmp_path, vehicle):
    trk = load_track("demo")
    runtime = GateNetRuntime()
    log = McapFlightLog(tmp_path / "flight.mcap")
    r = fly_sim(trk, vehicle, load_tuning("s5"), 1, state="vision", environment=environment("warehouse"), runtime=runtime, log=log)
    log.close(r.summary())
    replay = LogReplay(tmp_path / "flight.mcap")
    assert replay.camera_name == "right_centre" and len(replay.frames) == r.extra["vision"]["frames_taken"]
    cam = load_camera_set().camera("right_centre")
    program = OnboardProgram(trk, load_tuning("s5"), EstimatorParams.load(), cam, PerceptionPipeline(runtime, cam), seed=1)
    seen = []
    run_lockstep(replay, program, replay.sensors, replay.camera, replay.autopilot,
                 after_tick=lambda t: seen.append((t, program.estimator.state().position_ned_m.copy())))
    logged = read_topics(tmp_path / "flight.mcap", ["/control/state_used"])["/control/state_used"]
    flown = {round(m["t_s"], 2): np.array(m["position_ned_m"]) for m in logged}
    err = [np.linalg.norm(p - flown[round(t, 2)]) for t, p in seen if round(t, 2) in flown and t > 1.2]
    assert len(err) > 100
    # the same IMU and range samples, the frames through JPEG: the estimate follows the flight's
    assert np.median(err) < 0.3, np.percentile(err, [50, 90, 100])
    assert program.stats.measurements > 0.5 * r.extra["vision"]["measurements"]
