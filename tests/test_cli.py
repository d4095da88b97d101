"""The racer command: summaries, logs and clean failures (exit 2, one line, no traceback)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

RACER = [sys.executable, "-m", "racer"]


def run(*args, cwd=None):
    return subprocess.run([*RACER, *args], capture_output=True, text=True, cwd=cwd, timeout=120)


def test_help_lists_every_command():
    out = run("--help").stdout
    for cmd in ("fly", "tracks", "log", "dataset", "train", "export", "eval", "fit-drag", "odometry", "bench"):
        assert cmd in out


def test_fly_json_summary_and_log_info(tmp_path):
    log = tmp_path / "flight.mcap"
    res = run("fly", "--track", "demo", "--seed", "2", "--state", "truth", "--log", str(log), "--json")
    assert res.returncode == 0, res.stderr
    s = json.loads(res.stdout)
    for key in ("track", "seed", "finished", "end", "gates_passed", "gates_total", "lap_time_s", "mean_speed_mps", "top_speed_mps", "state_source", "sim_time_s", "wall_time_s", "log"):
        assert key in s
    assert s["finished"] and s["gates_passed"] == s["gates_total"] == 3
    assert s["state_source"] == "truth" and s["log"] == str(log)
    info = json.loads(run("log", "info", str(log), "--json").stdout)
    assert info["duration_s"] == pytest.approx(s["sim_time_s"], abs=0.05)
    topics = info["topics"]
    assert topics["/sensors/imu"] == pytest.approx(430 * s["sim_time_s"], rel=0.02)
    assert topics["/control/command"] == pytest.approx(50 * s["sim_time_s"], abs=2)
    assert topics["/race/gate_passage"] == 3 and topics["/race/summary"] == 1


def test_existing_log_is_never_overwritten(tmp_path):
    log = tmp_path / "mine.mcap"
    log.write_bytes(b"precious")
    res = run("fly", "--track", "demo", "--log", str(log))
    assert res.returncode == 2
    assert log.read_bytes() == b"precious"
    assert "already there" in res.stderr and "Traceback" not in res.stderr


def test_bad_track_exits_2_with_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    data = yaml.safe_load(Path("racer/data/tracks/demo.yaml").read_text())
    data["gate"]["depth_m"] = -0.2
    bad.write_text(yaml.safe_dump(data))
    res = run("fly", "--track", str(bad), "--no-log")
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "gate.depth_m" in lines[0] and str(bad) in lines[0]


def test_unreadable_log_exits_2(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file")
    res = run("log", "info", str(junk))
    assert res.returncode == 2 and "not a readable MCAP log" in res.stderr


def test_tracks_lists_the_shipped_tracks():
    out = run("tracks").stdout
    for name in ("demo", "washington", "baltimore", "littleton", "austin"):
        assert name in out


def test_bad_fly_options_of_the_flight_program_exit_2_with_one_line(tmp_path):
    for args, says in ((("--fault", "warp@1"), "--fault: unknown fault 'warp'"), (("--fault", "imu-nan@soon"), "--fault: expected KIND@T"),
                       (("--map", str(tmp_path / "none.yaml")), "none.yaml"), (("--believed-calibration", str(tmp_path / "c.yaml")), "c.yaml")):
        res = run("fly", "--track", "demo", "--no-log", *args)
        assert res.returncode == 2 and says in res.stderr and res.stderr.count("\n") == 1 and "Traceback" not in res.stderr, res.stderr


def test_log_recover_of_a_missing_log_is_an_error_and_writes_nothing(tmp_path):
    res = run("log", "recover", str(tmp_path / "gone.mcap"))
    assert res.returncode == 2 and "no such log" in res.stderr and not list(tmp_path.iterdir())
