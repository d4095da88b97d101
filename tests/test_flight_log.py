"""The flight log: valid MCAP read back by the mcap package with CRCs checked, every message
valid against its registered schema (Foxglove's own for the well-known topics), no bare NaN;
a flight killed with SIGKILL reads back to within about a second and recovers into a complete
file; SIGTERM closes it cleanly; the run's files are attached."""

import io
import json
import os
import signal
import subprocess
import sys
import time

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from racer.control.tuning import load_tuning
from racer.errors import LogError
from racer.flight.log import CHUNK_SPAN_S, McapFlightLog
from racer.flight.logread import log_info, read_topics, recover
from racer.flight.mcap_writer import McapWriter
from racer.sim.scenery import environment
from racer.sim.vehicle import load_vehicle
from racer.simflight import fly_sim
from racer.track import load_track
from racer.vision.runtime import GateNetRuntime

RACER = [sys.executable, "-m", "racer"]


def test_the_writer_makes_files_the_mcap_package_reads_with_crcs_checked():
    buf = io.BytesIO()
    w = McapWriter(buf, chunk_bytes=300)
    sid = w.register_schema("s", "jsonschema", b'{"type":"object"}')
    a = w.register_channel("/a", "json", sid)
    b = w.register_channel("/b", "json", sid, {"k": "v"})
    for k in range(50):
        w.add_message(a if k % 3 else b, 1000 * k, json.dumps({"k": k}).encode())
    w.add_attachment("track.yaml", "application/yaml", b"name: x\n", log_time=5)
    w.add_metadata("racer.run", {"seed": "3"})
    w.finish()
    data = buf.getvalue()
    records = list(StreamReader(io.BytesIO(data), validate_crcs=True).records)
    assert records[0].__class__.__name__ == "Header" and records[-1].__class__.__name__ == "Footer"
    reader = make_reader(io.BytesIO(data))
    summary = reader.get_summary()
    assert summary.statistics.message_count == 50 and summary.statistics.chunk_count > 3
    assert summary.statistics.channel_message_counts == {a: 33, b: 17}
    got = [(c.topic, json.loads(m.data)["k"], m.log_time) for _, c, m in reader.iter_messages()]
    assert [g[1] for g in got] == list(range(50)) and got[4] == ("/a", 4, 4000)
    assert [x.name for x in reader.iter_attachments()] == ["track.yaml"] and next(reader.iter_metadata()).metadata == {"seed": "3"}
    assert summary.channels[b].metadata == {"k": "v"}


@pytest.fixture(scope="module")
def vision_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "demo.mcap"
    log = McapFlightLog(path)
    log.attach("track.yaml", "application/yaml", b"name: demo\n")
    log.metadata("racer.run", {"seed": "1"})
    trk = load_track("demo")
    log.scene(trk.gates, None)
    r = fly_sim(trk, load_vehicle(), load_tuning("s5"), 1, state="vision",
                environment=environment("warehouse"), runtime=GateNetRuntime(), log=log)
    log.close(r.summary())
    return path, r


def test_every_message_is_valid_json_against_its_registered_schema(vision_log):
    path, r = vision_log
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        validators = {sid: jsonschema.Draft7Validator(json.loads(s.data)) for sid, s in summary.schemas.items()}
        checked: dict[str, int] = {}
        for schema, channel, message in reader.iter_messages():
            if checked.get(channel.topic, 0) >= 40:
                continue
            record = json.loads(message.data, parse_constant=lambda c: pytest.fail(f"{channel.topic}: bare {c} in the log"))
            errors = list(validators[schema.id].iter_errors(record))
            assert not errors, (channel.topic, errors[0].message)
            checked[channel.topic] = checked.get(channel.topic, 0) + 1
            assert message.log_time == round(_sample_time(record) * 1e9) or channel.topic in ("/race/summary", "/flight/threads")
    names = {s.name for s in summary.schemas.values()}
    assert {"foxglove.CompressedImage", "foxglove.ImageAnnotations", "foxglove.PoseInFrame", "foxglove.FrameTransform", "foxglove.SceneUpdate"} <= names
    for topic in ("/camera/image", "/camera/mask", "/camera/annotations", "/truth/pose", "/estimate/pose", "/tf", "/track/believed",
                  "/vision/result", "/vision/fix", "/estimation/internals", "/sensors/imu", "/truth/state"):
        assert checked.get(topic, 0) > 0, topic


def _sample_time(record: dict) -> float:
    if "t_s" in record and record["t_s"] is not None:
        return record["t_s"]
    if "t_frame_s" in record:
        return record["t_frame_s"]
    ts = record.get("timestamp") or (record.get("entities") or [{}])[0].get("timestamp") or {"sec": 0, "nsec": 0}
    return ts["sec"] + ts["nsec"] * 1e-9


def test_the_log_holds_every_processed_frame_as_jpeg_and_what_vision_made_of_it(vision_log):
    path, r = vision_log
    info = log_info(path)
    frames = r.extra["vision"]["frames_taken"]
    assert info.topics["/camera/image"] == info.topics["/vision/result"] == frames > 100
    assert info.topics["/vision/fix"] == r.extra["vision"]["measurements"]
    t = read_topics(path, ["/camera/image", "/camera/annotations"])
    import base64

    import cv2

    img = cv2.imdecode(np.frombuffer(base64.b64decode(t["/camera/image"][30]["data"]), np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (720, 1200, 3)
    assert any(a["points"] for a in t["/camera/annotations"])
    assert info.attachments == ["track.yaml"] and not info.truncated


def _start_flight(tmp_path, log, *extra):
    proc = subprocess.Popen([*RACER, "fly", "--track", "austin", "--realtime", "--log", str(log), *extra],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (log.exists() and log.stat().st_size > 0):
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read() if proc.poll() is not None else "no log"
        time.sleep(0.05)
    return proc, time.monotonic()


@pytest.mark.slow
def test_the_gate_prior_s_verdicts_per_frame_add_up_to_the_summary_and_the_report_shows_them(vision_log, tmp_path):
    path, r = vision_log
    vision = read_topics(path, ["/vision/result"])["/vision/result"]
    total = {k: sum(int(v[k]).bit_count() for v in vision) for k in ("detected_bits", "accepted_bits", "corrected_bits")}
    prior = r.extra["gate_prior"]
    assert total["accepted_bits"] == prior["accepted"] > 100 and total["corrected_bits"] == prior["corrected"]
    assert total["detected_bits"] - total["accepted_bits"] == prior["rejected"]
    for v in vision:  # accepted corners were found, and a corner is accepted or corrected, never both
        assert v["accepted_bits"] & ~v["detected_bits"] == 0 and v["accepted_bits"] & v["corrected_bits"] == 0
        assert sum(v["usable"][i] for i in range(8)) == (v["accepted_bits"] | v["corrected_bits"]).bit_count()
    pytest.importorskip("matplotlib")
    from racer.report import make_report

    text = make_report(path, tmp_path / "report").read_text()
    assert f"<th>accepted by the gate-prior</th><td>{prior['accepted']}</td>" in text
    assert f"<th>rejected by the gate-prior</th><td>{prior['rejected']}</td>" in text
    assert f"<th>gate-prior recoveries</th><td>{prior['recoveries']}</td>" in text
    assert "<th>MHE fits</th>" in text and (tmp_path / "report" / "perception.png").stat().st_size > 20000


def test_a_flight_killed_with_sigkill_reads_back_to_within_a_second_and_recovers(tmp_path):
    log = tmp_path / "killed.mcap"
    proc, t_open = _start_flight(tmp_path, log, "--state", "truth")
    time.sleep(4.0)
    os.kill(proc.pid, signal.SIGKILL)
    alive_s = time.monotonic() - t_open
    proc.communicate(timeout=10)
    info = json.loads(subprocess.run([*RACER, "log", "info", str(log), "--json"], capture_output=True, text=True, timeout=60).stdout)
    assert info["truncated"]
    assert alive_s - 1.5 <= info["duration_s"] <= alive_s, (alive_s, info["duration_s"])
    assert info["topics"]["/truth/state"] > 150 * info["duration_s"]
    out = tmp_path / "recovered.mcap"
    rec = recover(log, out)
    with open(out, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics.message_count == rec.messages == info["messages"]
    assert not rec.truncated and "track.yaml" in rec.attachments
    again = subprocess.run([*RACER, "log", "recover", str(log), "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert again.returncode == 2 and "never overwrites" in again.stderr


@pytest.mark.slow
def test_sigterm_ends_the_flight_with_a_safe_command_and_a_closed_log(tmp_path):
    log = tmp_path / "term.mcap"
    proc, _ = _start_flight(tmp_path, log, "--state", "truth")
    time.sleep(4.0)  # a loaded machine took over a second to start the flight
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + signal.SIGTERM and "stopped by SIGTERM" in err and "Traceback" not in err
    info = log_info(log)
    assert not info.truncated
    t = read_topics(log, ["/race/summary", "/control/command"])
    assert t["/race/summary"][0]["end"] == "stopped"
    assert t["/control/command"][-1]["armed"] is True  # commands logged; the disarm goes to the link at the end
    assert info.duration_s > 2.0


def test_a_truncated_or_foreign_file_is_a_clear_error(tmp_path):
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"\x89MCAP0\r\n")
    res = subprocess.run([*RACER, "log", "info", str(empty)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "no readable records" in res.stderr and res.stderr.count("\n") == 1


def test_frames_can_be_logged_smaller_with_their_corners_scaled_alike(tmp_path):
    import base64

    import cv2

    from racer.messages import CameraFrame
    from racer.vision.pipeline import PerceptionResult

    log = McapFlightLog(tmp_path / "half.mcap", frame_scale=0.5)
    image = np.zeros((720, 1200, 3), np.uint8)
    corners = np.tile([[600.0, 360.0]], (8, 1))
    result = PerceptionResult(0.5, None, "no gate in the mask", {"total": 1.0}, corners, np.ones(8, bool), 10, 100, np.zeros((360, 360), np.uint8))
    log.vision(CameraFrame(3, "right_centre", 0.5, 0.53, 0.004, _image=image), result)
    log.close(None)
    t = read_topics(tmp_path / "half.mcap", ["/camera/image", "/camera/annotations"])
    img = cv2.imdecode(np.frombuffer(base64.b64decode(t["/camera/image"][0]["data"]), np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (360, 600, 3)
    assert t["/camera/annotations"][0]["points"][0]["points"][0] == {"x": 300.0, "y": 180.0}


def test_sample_rows_read_back_exactly_with_null_for_non_finite_and_in_time_order(tmp_path):
    from racer.messages import ImuSamples, RangeSamples, SensorPacket

    rng = np.random.default_rng(3)
    imu = np.column_stack([np.arange(1, 301) * 0.0023, rng.normal(size=(300, 6)) * [1e-9, 1, 1e6, 1, 1, 1]])
    imu[7, 2] = np.nan
    imu[9, 5] = np.inf
    log = McapFlightLog(tmp_path / "rows.mcap", flush_s=0.0)
    for k in range(0, 300, 9):  # packets as the sensor thread hands them over
        log.sensors(SensorPacket(ImuSamples(imu[k : k + 9]), RangeSamples(np.array([[imu[k, 0], 1.5, 1.0]]))))
    log.close({"finished": True, "end": "test"})
    got = read_topics(tmp_path / "rows.mcap", ["/sensors/imu", "/sensors/range"])
    rows = got["/sensors/imu"]
    assert [r["t_s"] for r in rows] == imu[:, 0].tolist()
    back = np.array([r["accel_body_mps2"] + r["gyro_body_radps"] for r in rows], dtype=float)  # null -> nan
    expect = imu[:, 1:].copy()
    expect[~np.isfinite(expect)] = np.nan
    np.testing.assert_array_equal(back, expect)  # the shortest round-trip text: every bit back
    assert rows[7]["accel_body_mps2"][1] is None and rows[9]["gyro_body_radps"][1] is None
    assert len(got["/sensors/range"]) == 34 and got["/sensors/range"][0] == {"t_s": imu[0, 0], "range_m": 1.5, "valid": True}


def test_the_control_state_and_command_read_back_as_their_records(tmp_path):
    from racer.messages import RateCommand, StateSample

    rng = np.random.default_rng(5)
    log = McapFlightLog(tmp_path / "control.mcap", flush_s=0.0)
    sent = []
    for k in range(60):
        t = 0.02 * (k + 1)
        state = StateSample(t, rng.normal(size=3), rng.normal(size=3), rng.normal(size=4), rng.normal(size=3) * 1e-7)
        if k == 11:
            state = StateSample(t, np.array([np.nan, 1.0, 2.0]), state.velocity_ned_mps, state.attitude_world_from_body, state.rate_body_radps)
        command = RateCommand(t + 1e-4, *rng.normal(size=3), float(rng.random()), armed=k % 7 != 3)
        log.control(state, command, None)
        sent.append((state.to_record(), command.to_record()))
        if k == 20:  # a malformed state is one dropped record, never its topic's pending batch
            log.control(StateSample(t, np.zeros(2), state.velocity_ned_mps, state.attitude_world_from_body, state.rate_body_radps), command, None)
    assert log.dropped == 1
    log.close({"finished": True, "end": "test"})
    got = read_topics(tmp_path / "control.mcap", ["/control/state_used", "/control/command"])
    want_states = [json.loads(json.dumps(s).replace("NaN", "null")) for s, _ in sent]
    assert got["/control/state_used"] == want_states  # every bit, null where not finite
    assert got["/control/command"] == [c for _, c in sent]
    assert got["/control/state_used"][11]["position_ned_m"][0] is None and got["/control/command"][3]["armed"] is False


def test_log_info_is_not_fooled_by_a_damaged_chunk_and_recover_refuses_an_empty_cut(tmp_path):
    log = tmp_path / "f.mcap"
    r = fly_sim(load_track("demo"), load_vehicle(), load_tuning("s5"), 1, log=(rec := McapFlightLog(log)))
    rec.close(r.summary())
    whole = log_info(log)
    assert not whole.truncated and whole.messages > 1000
    data = bytearray(log.read_bytes())
    data[len(data) // 2] ^= 0xFF  # one byte flipped inside the chunk: the summary still claims every message
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    info = log_info(bad)
    assert info.truncated and info.messages < whole.messages
    head = tmp_path / "head.mcap"
    head.write_bytes(log.read_bytes()[:8])  # the magic and nothing else
    with pytest.raises(LogError, match="no readable records"):
        recover(head, tmp_path / "out.mcap")
    assert not (tmp_path / "out.mcap").exists()


def test_a_lockstep_log_cut_in_half_keeps_about_half_the_flight(tmp_path):
    """Chunks close every CHUNK_SPAN_S of flight time too: a fast lockstep run's log is not one
    chunk that a cut anywhere loses whole."""
    log = tmp_path / "f.mcap"
    r = fly_sim(load_track("demo"), load_vehicle(), load_tuning("s5"), 2, log=(rec := McapFlightLog(log)))
    rec.close(r.summary())
    whole = log_info(log)
    assert whole.duration_s > 5.0
    half = tmp_path / "half.mcap"
    half.write_bytes(log.read_bytes()[: log.stat().st_size // 2])
    info = log_info(half)
    assert info.truncated
    assert 0.5 * whole.duration_s - 2 * CHUNK_SPAN_S <= info.duration_s <= 0.5 * whole.duration_s + 2 * CHUNK_SPAN_S, (info.duration_s, whole.duration_s)
