"""Hostile inputs, file kind by file kind and option by option: each ends in exit code 2 and one
line naming the file and the field, never a traceback, a hang or a silently wrong flight.

The files are the shipped ones with one thing broken; the command is `racer fly`, which reads
every kind of file before anything flies. In-process (click's runner), so a case costs
milliseconds.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from racer.camera import CALIB_DIR
from racer.cli import main
from racer.config import DATA_DIR
from tests.conftest import DELETE, mutated

RUNNER = CliRunner()
MAX_LINE = 500


def fly(*args: str) -> tuple[int, str]:
    res = RUNNER.invoke(main, ["fly", "--state", "truth", "--no-log", *args], catch_exceptions=True)
    assert res.exception is None or isinstance(res.exception, SystemExit), f"{type(res.exception).__name__}: {res.exception}"
    return res.exit_code, res.stderr


def assert_clean_failure(code: int, err: str, *expected: str) -> None:
    lines = [ln for ln in err.splitlines() if ln.startswith("racer: error:")]
    assert code == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert len(lines[0]) <= MAX_LINE, len(lines[0])
    for e in expected:
        assert e in lines[0], (e, lines[0])


def shipped(kind: str, name: str) -> dict:
    return yaml.safe_load((DATA_DIR / kind / f"{name}.yaml").read_text())


def write(tmp_path: Path, data: object, name: str = "f.yaml") -> str:
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return str(p)


NAN, INF = float("nan"), float("inf")

# ---- tracks ---------------------------------------------------------------------------------
TRACK_CASES = [
    ("name", "../../x", "name"),
    ("name", "", "name"),
    ("name", "a b", "name"),
    ("name", "x" * 200, "name"),
    ("name", 42, "name"),
    ("description", "d" * 5000, "description"),
    ("gates.0.position_ned_m", [NAN, 0.0, -1.75], "gates[0].position_ned_m[0]"),
    ("gates.0.position_ned_m", [INF, 0.0, -1.75], "gates[0].position_ned_m[0]"),
    ("gates.0.position_ned_m", [1e300, 0.0, -1.75], "gates[0].position_ned_m[0]"),
    ("gates.0.position_ned_m", [12.0, -INF, -1.75], "gates[0].position_ned_m[1]"),
    ("gates.0.position_ned_m", [12.0, 0.0], "gates[0].position_ned_m"),
    ("gates.0.position_ned_m", [12.0, 0.0, -1.75, 1.0], "gates[0].position_ned_m"),
    ("gates.0.position_ned_m", "north", "gates[0].position_ned_m"),
    ("gates.0.position_ned_m", [True, 0.0, -1.75], "gates[0].position_ned_m"),
    ("gates.0.position_ned_m", [12.0, 0.0, 1.0], "under the floor"),
    ("gates.0.position_ned_m", [12.0, 0.0, -0.5], "under the floor"),
    ("gates.0.position_ned_m", [0.5, 0.0, -1.75], "from the podium"),
    ("gates.1.position_ned_m", [12.0, 0.5, -1.75], "apart"),
    ("gates.0.yaw_deg", True, "gates[0].yaw_deg"),
    ("gates.0.yaw_deg", NAN, "gates[0].yaw_deg"),
    ("gates.0.yaw_deg", 1e9, "gates[0].yaw_deg"),
    ("gates.0.yaw_deg", None, "gates[0].yaw_deg"),
    ("gates.0.pitch_deg", 120.0, "gates[0].pitch_deg"),
    ("gates.0.roll_deg", -INF, "gates[0].roll_deg"),
    ("gates.0.name", "g 1", "gates[0].name"),
    ("gates.0.name", "../g1", "gates[0].name"),
    ("gates.0.colour", "red", "gates[0].colour"),
    ("gates.1.name", "g1", "duplicate gate name"),
    ("gates", [], "gates"),
    ("gates", "g1", "gates"),
    ("time_limit_s", INF, "time_limit_s"),
    ("time_limit_s", 0, "time_limit_s"),
    ("time_limit_s", -5, "time_limit_s"),
    ("time_limit_s", 1e9, "time_limit_s"),
    ("time_limit_s", True, "time_limit_s"),
    ("altitude_m", 0, "altitude_m"),
    ("altitude_m", 100, "altitude_m"),
    ("altitude_m", NAN, "altitude_m"),
    ("density_altitude_m", 1e6, "density_altitude_m"),
    ("gate.inner_size_m", 0, "gate.inner_size_m"),
    ("gate.inner_size_m", -1, "gate.inner_size_m"),
    ("gate.inner_size_m", 4.0, "outer_size_m must be larger"),
    ("gate.outer_size_m", 50.0, "gate.outer_size_m"),
    ("gate.depth_m", NAN, "gate.depth_m"),
    ("gate", DELETE, "gate"),
    ("podium", DELETE, "podium"),
    ("podium.position_ned_m", [0.0, 0.0, 0.5], "under the floor"),
    ("podium.position_ned_m", [NAN, 0.0, -0.1], "podium.position_ned_m[0]"),
    ("podium.yaw_deg", "east", "podium.yaw_deg"),
    ("order", ["g1", "g2", "g9"], "unknown gate"),
    ("order", ["g1", "g1", "g2"], "listed twice"),
    ("order", [], "order"),
    ("speed", 3, "speed"),
]


@pytest.mark.parametrize(("field", "value", "expected"), TRACK_CASES, ids=[f"{f}={str(v)[:20]}" for f, v, _ in TRACK_CASES])
def test_a_broken_track_is_one_line_naming_the_field(tmp_path, field, value, expected):
    path = write(tmp_path, mutated(shipped("tracks", "demo"), field, value))
    code, err = fly("--track", path)
    assert_clean_failure(code, err, path, expected)


YAML_TEXTS = [
    ("", "expected a mapping"),
    ("- a\n- b\n", "expected a mapping"),
    ("name: demo\nname: other\n", "given twice"),
    ("a: [1, 2\n", "unreadable YAML"),
    ("a: {b: 1\n", "unreadable YAML"),
    ("\tname: demo\n", "unreadable YAML"),
    ("a: !!python/object/apply:os.system ['true']\n", "unreadable YAML"),
    ("a: &x [1]\n" + "".join(f"b{k}: *x\n" for k in range(1100)), "aliases"),
    ("name: demo\n" + "#" * (2 << 20) + "\n", "bytes"),
]


@pytest.mark.parametrize(("text", "expected"), YAML_TEXTS, ids=[e + str(i) for i, (_, e) in enumerate(YAML_TEXTS)])
def test_unreadable_yaml_is_one_line(tmp_path, text, expected):
    path = write(tmp_path, text)
    code, err = fly("--track", path)
    assert_clean_failure(code, err, path, expected)


def test_a_yaml_alias_bomb_is_refused_quickly_with_a_short_message(tmp_path):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"] + [f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 10) + "]" for k in range(1, 9)]
    path = write(tmp_path, "\n".join(lines) + "\n")
    t0 = time.perf_counter()
    code, err = fly("--track", path)
    assert_clean_failure(code, err, path)  # a billion items by reference: refused in a moment, in one short line
    assert time.perf_counter() - t0 < 2.0


def test_bytes_that_are_not_text_are_one_line(tmp_path):
    p = tmp_path / "t.yaml"
    p.write_bytes(b"\xff\xfe\x00garbage\x80\x81")
    code, err = fly("--track", str(p))
    assert_clean_failure(code, err, str(p), "cannot read")


def test_a_directory_or_a_missing_file_is_one_line(tmp_path):
    (tmp_path / "d.yaml").mkdir()
    assert_clean_failure(*fly("--track", str(tmp_path / "d.yaml")), "d.yaml")
    assert_clean_failure(*fly("--track", str(tmp_path / "none.yaml")), "file not found")


# ---- vehicles, tuning, estimator --------------------------------------------------------------
VEHICLE_CASES = [
    ("airframe.mass_kg.value", 100.0, "airframe.max_thrust_per_motor_n", "weight"),
    ("airframe.mass_kg.value", NAN, "airframe.mass_kg", ""),
    ("airframe.mass_kg.value", True, "airframe.mass_kg", "boolean"),
    ("airframe.mass_kg.unit", "g", "airframe.mass_kg.unit", "kg"),
    ("airframe.inertia_kgm2.value", [0.01, 0.01], "airframe.inertia_kgm2.value", "3 number"),
    ("airframe.inertia_kgm2.value", [0.01] * 40, "airframe.inertia_kgm2", ""),
    ("airframe.mass_kg", DELETE, "airframe.mass_kg", "missing"),
    ("airframe.max_thrust_per_motor_n.value", 1e9, "airframe.max_thrust_per_motor_n", ""),
    ("imu.rate_hz.value", 0.0, "imu.rate_hz", ""),
    ("range_finder.min_range_m.value", 150.0, "range_finder.min_range_m", ""),
    ("environment.gravity_mps2.value", INF, "environment.gravity_mps2", ""),
    ("integration.max_physics_step_s.value", 1.0, "integration.max_physics_step_s", ""),
]


@pytest.mark.parametrize(("field", "value", "where", "expected"), VEHICLE_CASES, ids=[f"{f}={str(v)[:12]}" for f, v, _, _ in VEHICLE_CASES])
def test_a_broken_vehicle_is_one_line_naming_the_field(tmp_path, field, value, where, expected):
    path = write(tmp_path, mutated(shipped("vehicles", "racer_ai"), field, value))
    assert_clean_failure(*fly("--vehicle", path), path, where, expected)


TUNING_CASES = [
    ({"thrust": {"min_throttle_frac": 0.9, "max_throttle_frac": 0.5}}, "min_throttle_frac"),
    ({"velocity": {"min_pitch_down_deg": 60.0, "max_pitch_down_deg": 30.0}}, "min_pitch_down_deg"),
    ({"thrust": {"kp_per_m": NAN}}, "thrust.kp_per_m"),
    ({"thrust": {"kp_per_m": True}}, "thrust.kp_per_m"),
    ({"speed": {"full_mps": 1e6}}, "speed.full_mps"),
    ({"speed": {"full_mps": -INF}}, "speed.full_mps"),
    ({"heading": {"camera": "up"}}, "heading.camera"),
    ({"control_rate_hz": 0}, "control_rate_hz"),
    ({"additions": {"boost": "yes please"}}, "additions.boost"),
    ({"nonsense": 1}, "nonsense"),
]


@pytest.mark.parametrize(("override", "where"), TUNING_CASES, ids=[w for _, w in TUNING_CASES])
def test_a_broken_tuning_is_one_line_naming_the_field(tmp_path, override, where):
    base = shipped("tuning", "s5")
    for k, v in override.items():
        base[k] = {**base.get(k, {}), **v} if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    path = write(tmp_path, base)
    assert_clean_failure(*fly("--tuning", path), path, where)


ESTIMATOR_CASES = [
    ({"mhe": {"min_fixes_to_jump": 0}}, "mhe.min_fixes_to_jump"),
    ({"mhe": {"max_residual_px": NAN}}, "mhe.max_residual_px"),
    ({"mhe": {"max_residual_px": INF}}, "mhe.max_residual_px"),
    ({"mhe": {"weight_distance_m": True}}, "mhe.weight_distance_m"),
    ({"mhe": {"nonsense": 1}}, "mhe.nonsense"),
    ({"odometry": {"model": "kalman"}}, "odometry.model"),
    ({"odometry": {"model": 2}}, "odometry.model"),
    ({"odometry": {"model": True}}, "odometry.model"),
]


@pytest.mark.parametrize(("override", "where"), ESTIMATOR_CASES, ids=[w for _, w in ESTIMATOR_CASES])
def test_a_broken_estimator_file_is_one_line_naming_the_field(tmp_path, override, where):
    base = shipped("estimators", "racer_ai")
    for k, v in override.items():
        base[k] = {**base.get(k, {}), **v}
    path = write(tmp_path, base)
    assert_clean_failure(*fly("--estimator", path), path, where)


# ---- camera calibration -----------------------------------------------------------------------
def calibration() -> dict:
    return yaml.safe_load((CALIB_DIR / "racer_ai.yaml").read_text())


CALIB_CASES = [
    ("cameras.0.calibration.distortion_coefficients", [NAN, 0.0, 0.0, 0.0], "distortion_coefficients"),
    ("cameras.0.calibration.distortion_coefficients", [-1.0, 0.0, 0.0, 0.0], "folds over"),
    ("cameras.0.calibration.distortion_coefficients", [0.1, 0.0], "distortion_coefficients"),
    ("cameras.0.calibration.camera_matrix", [574.0, 0.0, INF, 0.0, 574.0, 310.0, 0.0, 0.0, 1.0], "camera_matrix"),
    ("cameras.0.calibration.camera_matrix", [574.0, 0.0, 5000.0, 0.0, 574.0, 310.0, 0.0, 0.0, 1.0], "principal point"),
    ("cameras.0.calibration.camera_matrix", [-574.0, 0.0, 594.0, 0.0, 574.0, 310.0, 0.0, 0.0, 1.0], "fx"),
    ("cameras.0.calibration.camera_matrix", [1.0, 0.0, 594.0, 0.0, 1.0, 310.0, 0.0, 0.0, 1.0], "at least 10"),
    ("cameras.0.calibration.distortion_coefficients", [0.05, -0.3, 0.0, 0.0], "inside the image"),
    ("cameras.0.calibration.image_width", 16384, "image_width"),
    ("cameras.0.calibration.image_width", 0, "image_width"),
    ("cameras.0.calibration.image_height", 720.5, "image_height"),
    ("cameras.0.calibration.distortion_model", "pinhole", "distortion_model"),
    ("cameras.0.body_from_camera.translation_m", [1e9, 0.0, 0.0], "translation_m"),
    ("cameras.0.body_from_camera.yaw_deg", NAN, "yaw_deg"),
    ("rate_hz", 0, "rate_hz"),
    ("exposure_s", -1.0, "exposure_s"),
    ("timing.drop_probability", 1.0, "drop_probability"),
    ("cameras", [], "cameras"),
]


@pytest.mark.parametrize(("field", "value", "expected"), CALIB_CASES, ids=[f"{f.split('.')[-1]}={str(v)[:16]}" for f, v, _ in CALIB_CASES])
def test_a_broken_calibration_is_one_line_naming_the_field(tmp_path, field, value, expected):
    path = write(tmp_path, mutated(calibration(), field, value))
    assert_clean_failure(*fly("--calibration", path), path, expected)


# ---- names, paths and options -----------------------------------------------------------------
def test_a_local_file_named_like_a_shipped_track_never_shadows_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("demo").write_text("name: not-the-demo\n")
    code, err = fly("--track", "demo")
    assert code == 0 and "flying demo" in err
    Path("mine").write_text("name: mine\n")
    assert_clean_failure(*fly("--track", "mine"), "not a shipped track", "./mine")


OPTION_CASES = [
    (["--seed", "-1"], "--seed"),
    (["--seed", "1.5"], "--seed"),
    (["--seed", "abc"], "--seed"),
    (["--seed", str(2**64)], "--seed"),
    (["--track", "nosuch"], "not a shipped track"),
    (["--track", ""], "not a shipped track"),
    (["--tuning", "s9"], "not a shipped tuning"),
    (["--vehicle", "boat"], "not a shipped vehicle"),
    (["--estimator", "oracle"], "not a shipped estimator"),
    (["--calibration", "fisheye9"], "not a shipped calibration"),
    (["--state", "psychic"], "--state"),
    (["--fault", "imu-nan"], "imu-nan"),
    (["--fault", "meteor@3"], "meteor"),
    (["--fault", "imu-nan@-1"], "imu-nan@-1"),
    (["--fault", "imu-nan@nan"], "imu-nan@nan"),
    (["--fault", "imu-nan@inf"], "imu-nan@inf"),
    (["--fault", "imu-nan@3+-1"], "imu-nan@3+-1"),
    (["--fault", "imu-nan@500"], "time limit"),
    (["--vision-latency", "-0.1"], "vision"),
    (["--vision-latency", "nan"], "vision"),
    (["--vision-latency", "soon"], "vision"),
    (["--log-frame-scale", "0"], "--log-frame-scale"),
    (["--log-frame-scale", "2"], "--log-frame-scale"),
    (["--environment", "moon"], "moon"),
]


@pytest.mark.parametrize(("args", "expected"), OPTION_CASES, ids=[" ".join(a) for a, _ in OPTION_CASES])
def test_a_bad_option_is_exit_2_and_one_line(args, expected):
    res = RUNNER.invoke(main, ["fly", "--state", "truth", "--no-log", *args])
    assert res.exit_code == 2, (res.exit_code, res.stderr)
    assert "Traceback" not in res.stderr and expected in res.stderr, res.stderr
    assert max(len(ln) for ln in res.stderr.splitlines()) <= MAX_LINE


def test_a_flight_that_does_not_finish_exits_3_and_one_that_finishes_0(tmp_path):
    short = mutated(shipped("tracks", "demo"), "time_limit_s", 1.0)
    code, err = fly("--track", write(tmp_path, short, "short.yaml"))
    assert code == 3, err
    code, err = fly("--track", "demo")
    assert code == 0, err


def test_a_vehicle_too_heavy_to_fly_is_refused_at_load_not_flown(tmp_path):
    heavy = mutated(shipped("vehicles", "racer_ai"), "airframe.mass_kg.value", 100.0)
    code, err = fly("--vehicle", write(tmp_path, heavy))
    assert_clean_failure(code, err, "weight", "1.2")


# ---- outputs ---------------------------------------------------------------------------------
def test_nothing_is_overwritten_or_written_through_a_link(tmp_path):
    there = tmp_path / "model.onnx"
    there.write_bytes(b"mine")
    ck = tmp_path / "best.pt"
    ck.write_bytes(b"x")
    res = RUNNER.invoke(main, ["export", "--checkpoint", str(ck), "--out", str(there)])
    assert res.exit_code == 2 and "--force" in res.stderr and there.read_bytes() == b"mine", res.stderr
    link = tmp_path / "link.onnx"
    link.symlink_to(tmp_path / "elsewhere" / "target.onnx")  # dangling: a write would create the target
    res = RUNNER.invoke(main, ["export", "--checkpoint", str(ck), "--out", str(link), "--force"])
    assert res.exit_code == 2 and "symbolic link" in res.stderr and not (tmp_path / "elsewhere").exists(), res.stderr
    res = RUNNER.invoke(main, ["export", "--checkpoint", str(ck)])
    assert res.exit_code == 2 and "--out" in res.stderr  # no default target: the shipped model is never replaced by accident


def test_json_is_strict_with_null_for_what_is_not_finite():
    import json

    from racer.outputs import json_text

    text = json_text({"a": float("nan"), "b": [1.0, float("inf")], "c": np.float32(2.5), "d": np.array([np.nan, 1.0])})
    assert json.loads(text, parse_constant=lambda c: pytest.fail(c)) == {"a": None, "b": [1.0, None], "c": 2.5, "d": [None, 1.0]}


# ---- every command, with files that are not what they claim -----------------------------------
def _hostile_files(tmp_path: Path) -> dict[str, Path]:
    import pickle

    files = {
        "empty": b"",
        "text": b"name: demo\n",
        "random": bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8)),
        "mcap-magic-only": b"\x89MCAP0\r\n",
        "mcap-cut": b"\x89MCAP0\r\n\x01\x10\x00\x00\x00\x00\x00\x00\x00xx",
        "pickle-with-code": pickle.dumps({"model": __import__("os").system}),
    }
    out = {}
    for name, data in files.items():
        p = tmp_path / f"{name}.bin"
        p.write_bytes(data)
        out[name] = p
    (tmp_path / "a-folder").mkdir()
    out["folder"] = tmp_path / "a-folder"
    out["missing"] = tmp_path / "missing.bin"
    return out


COMMANDS = [
    ("log info {f}", ["empty", "text", "random", "mcap-magic-only", "folder", "missing"]),
    ("log recover {f} --out {tmp}/r-{name}.mcap", ["empty", "text", "random", "folder", "missing"]),
    ("fit-drag {f}", ["empty", "text", "random", "mcap-magic-only", "mcap-cut", "folder", "missing"]),
    ("odometry {f}", ["empty", "text", "random", "mcap-cut", "folder", "missing"]),
    ("export --checkpoint {f} --out {tmp}/e-{name}.onnx", ["empty", "text", "random", "pickle-with-code", "folder", "missing"]),
    ("train --data {tmp}/a-folder --out {tmp}/run-{name} --resume {f} --epochs 1", ["empty", "random", "pickle-with-code", "missing"]),
    ("eval gatenet --data {tmp}/a-folder --model {f}", ["empty", "text", "random", "folder", "missing"]),
    ("bench latency --frames 1 --model {f}", ["empty", "random", "missing"]),
    ("quantize --model {f} --data {tmp}/a-folder --out {tmp}/q-{name}.onnx", ["empty", "text", "random", "folder", "missing"]),
    ("quantize --model models/gatenet-lite-effnet.onnx --data {f} --out {tmp}/q-{name}.onnx", ["empty", "text", "folder", "missing"]),
    ("fly --state truth --no-log --map {f}", ["empty", "random", "folder", "missing"]),
    ("fly --state truth --no-log --believed-calibration {f}", ["empty", "text", "random", "missing"]),
]
COMMAND_CASES = [(cmd, name) for cmd, names in COMMANDS for name in names]


@pytest.mark.parametrize(("command", "name"), COMMAND_CASES, ids=[f"{c.split(' {')[0]}<-{n}" for c, n in COMMAND_CASES])
def test_every_command_refuses_a_file_that_is_not_what_it_claims(tmp_path, command, name):
    files = _hostile_files(tmp_path)
    args = command.format(f=files[name], tmp=tmp_path, name=name).split()
    res = RUNNER.invoke(main, args)
    assert res.exception is None or isinstance(res.exception, SystemExit), f"{type(res.exception).__name__}: {res.exception}"
    assert res.exit_code == 2, (res.exit_code, res.stdout[-300:], res.stderr[-300:])
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert lines and "Traceback" not in res.stderr and max(len(ln) for ln in lines) <= MAX_LINE, res.stderr
    assert not (tmp_path / "pwned").exists()


DATASET_CASES = [
    (["dataset", "make", "{tmp}/ds", "--n", "0"], "--n"),
    (["dataset", "make", "{tmp}/ds", "--n", "-3"], "--n"),
    (["dataset", "make", "{tmp}/file.bin", "--n", "1"], "file.bin"),
    (["dataset", "make", "{tmp}/ds", "--n", "1", "--calibration", "nosuch"], "nosuch"),
    (["train", "--data", "{tmp}/nothing", "--out", "{tmp}/r"], "nothing"),
    (["train", "--data", "{tmp}/empty-folder", "--out", "{tmp}/r", "--epochs", "1"], "empty-folder"),
    (["train", "--data", "{tmp}/empty-folder", "--out", "{tmp}/r", "--epochs", "0"], "--epochs"),
    (["train", "--data", "{tmp}/empty-folder", "--out", "{tmp}/r", "--lr", "0"], "--lr"),
    (["train", "--data", "{tmp}/empty-folder", "--out", "{tmp}/r", "--filters", "1,2"], "--filters"),
    (["eval", "gatenet", "--data", "{tmp}/empty-folder"], "empty-folder"),
    (["eval", "pipeline", "--data", "{tmp}/empty-folder"], "empty-folder"),
    (["bench", "latency", "--frames", "0"], "--frames"),
    (["bench", "latency", "--frames", "1", "--seed", "-1"], "--seed"),
    (["dataset", "make", "{tmp}/ds", "--n", "1", "--seed", "-1"], "--seed"),
    (["dataset", "make", "{tmp}/ds", "--n", "1", "--seed", str(2**64)], "--seed"),
    (["train", "--data", "{tmp}/empty-folder", "--out", "{tmp}/r", "--seed", "-1"], "--seed"),
    (["log", "info", "{tmp}/missing.mcap"], "missing.mcap"),
]


@pytest.mark.parametrize(("args", "expected"), DATASET_CASES, ids=[" ".join(a[:3]) + f"[{i}]" for i, (a, _) in enumerate(DATASET_CASES)])
def test_data_commands_refuse_bad_arguments_in_one_line(tmp_path, args, expected):
    (tmp_path / "empty-folder").mkdir()
    (tmp_path / "file.bin").write_bytes(b"x")
    res = RUNNER.invoke(main, [a.format(tmp=tmp_path) for a in args])
    assert res.exception is None or isinstance(res.exception, SystemExit), f"{type(res.exception).__name__}: {res.exception}"
    assert res.exit_code == 2, (res.exit_code, res.stderr[-300:])
    assert "Traceback" not in res.stderr and expected in res.stderr, res.stderr


# ---- what is valid stays valid ------------------------------------------------------------------
def test_yaml_merge_keys_with_overrides_and_yaml12_floats_load(tmp_path):
    from racer.config import read_yaml

    p = tmp_path / "m.yaml"
    p.write_text("base: &b {fx: 1.0, fy: 2.0}\ncam: {<<: *b, fx: 3}\nsmall: 1e-3\nversion: 1.2.3\n")
    assert read_yaml(p) == {"base": {"fx": 1.0, "fy": 2.0}, "cam": {"fx": 3, "fy": 2.0}, "small": 0.001, "version": "1.2.3"}
    p.write_text("altitude_m: ._e5\n")  # a scalar that looks like a float but is none
    assert read_yaml(p) == {"altitude_m": "._e5"}


def test_one_gate_flown_twice_and_a_flat_gate_low_down_are_valid_tracks(tmp_path):
    from racer.track import load_track

    fig8 = shipped("tracks", "demo")
    fig8["gates"].append({"name": "g1-again", "position_ned_m": fig8["gates"][0]["position_ned_m"], "yaw_deg": 180})
    fig8["order"] = ["g1", "g2", "g3", "g1-again"]
    assert len(load_track(write(tmp_path, fig8, "fig8.yaml")).gates) == 4
    flat = mutated(shipped("tracks", "demo"), "gates.2", {"name": "g3", "position_ned_m": [33.0, 13.0, -0.5], "yaw_deg": 55, "pitch_deg": 90})
    assert load_track(write(tmp_path, flat, "flat.yaml")).gates[2].center_ned_m[2] == -0.5


def test_a_wide_lens_that_folds_only_outside_the_image_is_valid(tmp_path):
    from racer.camera import load_camera_set

    cal = mutated(calibration(), "cameras.0.calibration.distortion_coefficients", [0.05638, -0.01622, 0.004, -0.003])
    assert load_camera_set(write(tmp_path, cal)).cameras[0].k[3] == -0.003


def test_train_never_overwrites_another_run(tmp_path):
    pytest.importorskip("torch")
    run = tmp_path / "run"
    run.mkdir()
    (run / "best.pt").write_bytes(b"precious")
    for sub in ("images", "masks"):
        (tmp_path / "data" / sub).mkdir(parents=True)
    res = RUNNER.invoke(main, ["train", "--data", str(tmp_path / "data"), "--out", str(run), "--epochs", "1"])
    assert res.exit_code == 2 and "another run" in res.stderr and (run / "best.pt").read_bytes() == b"precious", res.stderr


# ---- found by a hostile sweep -----------------------------------------------------------------
SWEEP_TRACK_CASES = [
    ("gates.0.yaw_deg", "90", "expected a number, got text"),
    ("altitude_m", "1.75", "expected a number, got text"),
    ("gates.0.position_ned_m", ["12", "0", "-1.75"], "expected a number, got text"),
    ("density_altitude_m", 5000, "too thin"),
    ("gates.0.position_ned_m", [12.0, 0.0, -14.0], "ceiling"),
    ("podium.position_ned_m", [0.0, 0.0, -13.0], "ceiling"),
    ("altitude_m", 16.0, "altitude_m"),
]


@pytest.mark.parametrize(("field", "value", "expected"), SWEEP_TRACK_CASES, ids=[f"{f}={v}" for f, v, _ in SWEEP_TRACK_CASES])
def test_quoted_numbers_thin_air_and_the_ceiling_are_refused(tmp_path, field, value, expected):
    path = write(tmp_path, mutated(shipped("tracks", "demo"), field, value))
    assert_clean_failure(*fly("--track", path), expected)


def test_yaml_11_forms_are_text_not_numbers_or_booleans(tmp_path):
    text = (DATA_DIR / "tracks" / "demo.yaml").read_text().replace("time_limit_s: 30", "time_limit_s: 0:30")
    assert_clean_failure(*fly("--track", write(tmp_path, text)), "time_limit_s", "text")
    tun = shipped("tuning", "s5")
    tun["additions"] = {**tun.get("additions", {}), "boost": "no"}
    assert_clean_failure(*fly("--tuning", write(tmp_path, tun, "t.yaml")), "additions.boost", "true or false")


def test_special_and_impossible_paths_are_one_line(tmp_path):
    import os

    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    assert_clean_failure(*fly("--track", str(fifo)), "not a regular file")  # a pipe with no writer would never end
    long = "a" * 300
    res = RUNNER.invoke(main, ["fly", "--state", "truth", "--log", str(tmp_path / f"{long}.mcap")])
    assert res.exit_code == 2 and "cannot be written here" in res.stderr, res.stderr
    (tmp_path / "afile").write_text("x")
    res = RUNNER.invoke(main, ["export", "--checkpoint", str(tmp_path / "afile"), "--out", str(tmp_path / "afile" / "m.onnx")])
    assert res.exit_code == 2 and "cannot be written here" in res.stderr, res.stderr


def test_options_that_would_be_ignored_or_clobber_are_refused(tmp_path):
    assert_clean_failure(*fly("--map", ""), "not a shipped track")
    res = RUNNER.invoke(main, ["fly", "--state", "truth", "--no-log", "--log", str(tmp_path / "x.mcap")])
    assert res.exit_code == 2 and "--no-log" in res.stderr
    assert_clean_failure(*fly("--model", str(tmp_path / "none.onnx")), "no such model file")
    ck = tmp_path / "ck.pt"
    ck.write_bytes(b"x")
    res = RUNNER.invoke(main, ["export", "--checkpoint", str(ck), "--out", str(ck), "--force"])
    assert res.exit_code == 2 and "different files" in res.stderr and ck.read_bytes() == b"x"
    res = RUNNER.invoke(main, ["export", "--checkpoint", str(ck), "--out", str(tmp_path / "s.onnx"), "--weights", str(tmp_path / "s.onnx")])
    assert res.exit_code == 2 and "different files" in res.stderr


def test_a_believed_camera_of_another_size_is_refused(tmp_path):
    cal = calibration()
    for cam in cal["cameras"]:
        cam["calibration"]["image_width"], cam["calibration"]["image_height"] = 640, 480
        cam["calibration"]["camera_matrix"][2], cam["calibration"]["camera_matrix"][5] = 320.0, 240.0
    assert_clean_failure(*fly("--believed-calibration", write(tmp_path, cal)), "image sizes")


def test_a_data_set_is_never_mixed_into_other_files_or_written_through_a_link(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    res = RUNNER.invoke(main, ["dataset", "make", str(mine), "--n", "1"])
    assert res.exit_code == 2 and "other files" in res.stderr and sorted(p.name for p in mine.iterdir()) == ["thesis.tex"]
    (tmp_path / "link").symlink_to(tmp_path / "elsewhere")
    res = RUNNER.invoke(main, ["dataset", "make", str(tmp_path / "link"), "--n", "1"])
    assert res.exit_code == 2 and "symbolic link" in res.stderr and not (tmp_path / "elsewhere").exists()


def test_fit_drag_uses_the_log_own_track_and_refuses_another(tmp_path):
    log = tmp_path / "demo.mcap"
    assert RUNNER.invoke(main, ["fly", "--track", "demo", "--state", "truth", "--seed", "1", "--log", str(log)]).exit_code == 0
    res = RUNNER.invoke(main, ["fit-drag", str(log), "--track", "austin"])
    assert res.exit_code == 2 and "not the --track given" in res.stderr, res.stderr
    short = mutated(shipped("tracks", "demo"), "time_limit_s", 1.0)
    crashed = tmp_path / "short.mcap"
    RUNNER.invoke(main, ["fly", "--track", write(tmp_path, short, "short.yaml"), "--state", "truth", "--log", str(crashed)])
    res = RUNNER.invoke(main, ["fit-drag", str(crashed)])
    assert res.exit_code == 2 and "passed no gate" in res.stderr, res.stderr
    est = shipped("estimators", "racer_ai")
    est["odometry"] = {**est["odometry"], "model": "inertial"}
    res = RUNNER.invoke(main, ["fit-drag", str(log), "--estimator", write(tmp_path, est, "inertial.yaml")])
    assert res.exit_code == 2 and "no drag to fit" in res.stderr and "Traceback" not in res.stderr, res.stderr


def test_a_calibration_without_the_camera_the_track_needs_is_refused_before_flying(tmp_path):
    cal = calibration()
    cal["cameras"] = [c for c in cal["cameras"] if c["name"] != "right_centre"]
    path = write(tmp_path, cal)
    res = RUNNER.invoke(main, ["fly", "--track", "demo", "--no-log", "--calibration", path])
    assert res.exit_code == 2 and "no right_centre camera" in res.stderr and "flying" not in res.stderr, res.stderr


@pytest.mark.parametrize(("kind", "field"), [("tuning", "name"), ("estimators", "name")])
def test_names_in_every_file_are_safe(tmp_path, kind, field):
    base = shipped(kind, "s5" if kind == "tuning" else "racer_ai")
    base[field] = "../../etc/x\n"
    option = "--tuning" if kind == "tuning" else "--estimator"
    assert_clean_failure(*fly(option, write(tmp_path, base)), "name", "safe as a file name")


def test_a_camera_name_is_safe(tmp_path):
    path = write(tmp_path, mutated(calibration(), "cameras.0.name", "../../x"))
    assert_clean_failure(*fly("--calibration", path), "cameras[0].name", "safe as a file name")


def test_a_map_with_another_number_of_gates_flies_with_a_warning(tmp_path):
    text = (Path(__file__).resolve().parent.parent / "racer" / "data" / "tracks" / "demo.yaml").read_text()
    short = tmp_path / "short.yaml"
    short.write_text(text.replace("  - {name: g3, position_ned_m: [33.0, 13.0, -1.75], yaw_deg: 55}\n", "").replace("order: [g1, g2, g3]", "order: [g1, g2]"))
    code, err = fly("--track", "demo", "--map", str(short))
    assert "warning: the map" in err and "has 2 gates, the track 3" in err and "Traceback" not in err, err
    assert code in (0, 3), err
    code, err = fly("--track", "demo")
    assert code == 0 and "warning" not in err, err


def test_click_own_errors_are_one_line_and_non_finite_options_are_refused():
    for args, field in ((["fly", "--seed", "-5"], "--seed"), (["fly", "--no-log", "--log-frame-scale", "nan"], "--log-frame-scale"),
                        (["train", "--data", ".", "--out", "x", "--lr", "nan"], "--lr"), (["train", "--data", ".", "--out", "x", "--lr", "inf"], "--lr"),
                        (["train", "--data", ".", "--out", "x", "--positive-weight", "nan"], "--positive-weight"),
                        (["bench", "latency", "--threads", "99999999999"], "--threads"), (["fly", "--bogus"], "--bogus")):
        res = RUNNER.invoke(main, args)
        assert_clean_failure(res.exit_code, res.stderr, field)
        assert "Usage:" not in res.stderr


def test_a_yaml_set_is_refused_where_order_matters(tmp_path):
    text = (Path(__file__).resolve().parent.parent / "racer" / "data" / "tracks" / "demo.yaml").read_text()
    bad = tmp_path / "set.yaml"
    bad.write_text(text.replace("order: [g1, g2, g3]", "order: !!set {g1, g2, g3}"))
    assert_clean_failure(*fly("--track", str(bad)), "!!set")


def test_logs_that_are_pipes_damaged_or_hold_faults_give_one_line_or_a_result(tmp_path):
    import json as _json

    from racer.flight.log import McapFlightLog

    fifo = tmp_path / "f.mcap"
    os.mkfifo(fifo)
    for cmd in ("fit-drag", "odometry"):
        res = RUNNER.invoke(main, [cmd, str(fifo)])
        assert_clean_failure(res.exit_code, res.stderr, "not a regular file")
    log = tmp_path / "nan.mcap"  # IMU samples that are NaN for 0.5 s: skipped, as the estimator skips them
    res = RUNNER.invoke(main, ["fly", "--track", "demo", "--state", "truth", "--fault", "imu-nan@0.5+0.5", "--log", str(log)])
    assert res.exit_code == 0, res.stderr
    for cmd in (["fit-drag", str(log)], ["fit-drag", str(log), "--objective", "truth"], ["odometry", str(log), "--json"]):
        res = RUNNER.invoke(main, cmd)
        assert res.exit_code == 0 and "Traceback" not in res.stderr, (cmd, res.stderr[-400:])
    out = _json.loads(RUNNER.invoke(main, ["odometry", str(log), "--json"]).stdout)
    assert "NaN" not in _json.dumps(out) and any(v is not None for v in _json.dumps(out).split(",")), out
    odd = tmp_path / "odd.mcap"  # an IMU sample with four gyro values, in a log racer's own writer made
    rec = McapFlightLog(odd)
    rec.write("/sensors/imu", 0.0, {"t_s": 0.0, "accel_body_mps2": [0.0, 0.0, -9.8], "gyro_body_radps": [0.0, 0.0, 0.0, 1.0]})
    rec.close()
    res = RUNNER.invoke(main, ["odometry", str(odd)])
    assert_clean_failure(res.exit_code, res.stderr, "/sensors/imu", "expected 3 numbers")


def test_an_eval_folder_with_a_pipe_for_an_image_ends(tmp_path):
    import cv2

    (tmp_path / "images").mkdir()
    (tmp_path / "masks").mkdir()
    cv2.imwrite(str(tmp_path / "images" / "img_0.png"), np.zeros((32, 32, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "masks" / "mask_0.png"), np.zeros((32, 32), np.uint8))
    os.mkfifo(tmp_path / "images" / "img_1.png")
    cv2.imwrite(str(tmp_path / "masks" / "mask_1.png"), np.zeros((32, 32), np.uint8))
    res = RUNNER.invoke(main, ["eval", "gatenet", "--data", str(tmp_path)])
    assert_clean_failure(res.exit_code, res.stderr, "img_1.png", "not a readable image")


def test_export_refuses_a_hard_link_between_its_files_and_a_model_that_is_not_a_number(tmp_path):
    torch = pytest.importorskip("torch")
    from racer.training.gatenet import GateNet
    from racer.vision.config import GateNetConfig

    cfg = GateNetConfig.from_dict({"name": "tiny", "input_size_px": 32, "filters": [4, 4, 4, 4], "width": 1.0, "convs_per_level": [1, 1, 1, 1]})
    model = GateNet(cfg)
    ck = tmp_path / "ck.pt"
    torch.save({"config": cfg.to_dict(), "model": model.state_dict(), "epoch": 1}, ck)
    os.link(ck, tmp_path / "hard.pt")
    before = ck.read_bytes()
    res = RUNNER.invoke(main, ["export", "--checkpoint", str(ck), "--out", str(tmp_path / "m.onnx"), "--weights", str(tmp_path / "hard.pt"), "--force"])
    assert res.exit_code == 2 and "different files" in res.stderr and ck.read_bytes() == before, res.stderr
    state = model.state_dict()
    state["head.bias"][:] = float("nan")
    torch.save({"config": cfg.to_dict(), "model": state, "epoch": 1}, tmp_path / "nan.pt")
    res = RUNNER.invoke(main, ["export", "--checkpoint", str(tmp_path / "nan.pt"), "--out", str(tmp_path / "nan.onnx")])
    assert_clean_failure(res.exit_code, res.stderr, "not all finite")
    assert not (tmp_path / "nan.onnx").exists()


def test_options_that_cannot_act_are_refused_or_warned_about():
    assert_clean_failure(*fly("--realtime", "--vision-latency", "0.9"), "--vision-latency", "lockstep")
    code, err = fly("--track", "demo", "--fault", "imu-nan@1+0.5", "--fault", "link-loss@2+0.1")
    assert code == 0 and "warning: --fault imu-nan does nothing with --state truth" in err and "link-loss does" not in err, err
    code, err = fly("--track", "demo", "--environment", "warehouse", "--vision-latency", "0.03")
    assert code == 0 and "warning: --environment, --vision-latency does nothing with --state truth" in err, err
    code, err = fly("--track", "demo", "--look", "real")
    assert code == 0 and "warning: --look does nothing with --state truth" in err, err
    assert_clean_failure(*fly("--track", "demo", "--look", "glossy"), "--look")


def test_data_sets_and_training_runs_refuse_what_they_cannot_mean(tmp_path):
    """A resumed data set is known by its calibration's contents, not its name; an empty split
    gives no mean; filters below GateNet's 4 channels a level are refused; a resume names
    what differs."""
    pytest.importorskip("torch")
    from racer.training.dataset import DatasetError, make_dataset

    calib = (Path(__file__).resolve().parent.parent / "calib" / "racer_ai.yaml").read_text()
    cal = tmp_path / "cal.yaml"
    cal.write_text(calib)
    ds = tmp_path / "ds"
    make_dataset(ds, 1, 0, calibration=str(cal))
    make_dataset(ds, 2, 0, calibration=f"{tmp_path}/./cal.yaml")  # the same contents under another name resume
    cal.write_text(calib.replace("image_width: 1200", "image_width: 1201", 1))
    with pytest.raises(DatasetError, match="other contents"):
        make_dataset(ds, 3, 0, calibration=str(cal))
    res = RUNNER.invoke(main, ["eval", "gatenet", "--data", str(ds), "--split", "val"])
    assert_clean_failure(res.exit_code, res.stderr, "holds no images")
    res = RUNNER.invoke(main, ["train", "--data", str(ds), "--out", str(tmp_path / "run"), "--filters", "1,1,1,1"])
    assert_clean_failure(res.exit_code, res.stderr, "--filters", "from 4 to 1024")


def test_a_log_given_twice_is_refused_and_training_options_that_contradict_are_refused(tmp_path):
    log = tmp_path / "a.mcap"
    log.write_bytes(b"x")
    for cmd in ("fit-drag", "odometry"):
        res = RUNNER.invoke(main, [cmd, str(log), str(tmp_path / "." / "a.mcap")])
        assert_clean_failure(res.exit_code, res.stderr, "given twice")
    pytest.importorskip("torch")
    from racer.training.train import TrainError, TrainOptions, train

    with pytest.raises(TrainError, match="give one"):
        train(tmp_path, tmp_path / "run", TrainOptions(config="lite", epochs=1), resume=log, init=log)
