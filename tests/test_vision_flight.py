"""Flying on vision: the estimator with the full perception pipeline in the loop, and the
drag identification and odometry comparison on flight logs (racer fit-drag, racer odometry)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from racer.camera import load_camera_set
from racer.control.tuning import load_tuning
from racer.estimation.params import EstimatorParams
from racer.simflight import fly_sim
from racer.sim.scenery import environment
from racer.sim.vehicle import load_vehicle
from racer.track import load_track
from racer.vision.runtime import DEFAULT_CPU_MODEL, GateNetRuntime

RACER = [sys.executable, "-m", "racer"]


def run(*args):
    return subprocess.run([*RACER, *args], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def truth_logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    paths = []
    for seed in (1, 2):
        p = d / f"austin{seed}.mcap"
        res = run("fly", "--track", "austin", "--seed", str(seed), "--state", "truth", "--log", str(p), "--json")
        assert res.returncode == 0, res.stderr
        paths.append(p)
    return paths


def test_demo_on_vision_for_several_seeds():
    trk = load_track("demo")
    cams, params, runtime = load_camera_set(), EstimatorParams.load(), GateNetRuntime()
    results = []
    for seed in range(6):
        r = fly_sim(trk, load_vehicle(), load_tuning("s5"), seed, state="vision", cameras=cams, params=params, environment=environment("warehouse"), runtime=runtime)
        results.append(r.summary())
    for s in results:
        assert s["state_source"] == "vision"
        assert s["calibration"]["calibrated"] and s["takeoff_t_s"] == pytest.approx(1.0)
    assert sum(s["vision"]["measurements"] for s in results) > 300 and sum(s["estimator"]["mhe_fits"] for s in results) > 60
    for s in results:  # the stage times of the frames that ran each stage (a table, not a timing test)
        st = s["vision"]["stage_median_ms"]
        assert set(st) == {"preprocess", "gatenet", "snake_gate", "gate_prior", "pnp", "total"} and 0 < st["snake_gate"] < st["total"]
    # measured: 10 of seeds 0-9 finish; at least half of these six must
    assert sum(s["finished"] for s in results) >= 3, [s["end_detail"] for s in results]
    errors = [e for s in results for e in s["estimate_error_at_gates_m"]]
    assert np.median(errors) < 1.0


def test_fit_drag_identifies_a_plausible_drag_and_writes_a_file(truth_logs, tmp_path):
    out = tmp_path / "est.yaml"
    res = run("fit-drag", *map(str, truth_logs), "--out", str(out), "--json")
    assert res.returncode == 0, res.stderr
    fit = json.loads(res.stdout)
    # the simulator's drag is rotor drag (0.3 1/s) plus quadratic body drag: a linear fit
    # lands above the rotor part and below a few 1/s
    assert 0.3 <= fit["drag_x_per_s"] <= 1.0 and 0.3 <= fit["drag_y_per_s"] <= 1.0
    loaded = EstimatorParams.load(out)
    # the estimator's own model by default (the paper's alpha); the rotor plane's is kept
    assert fit["model"] == "alpha" and loaded.odometry.drag_x_per_s == pytest.approx(fit["drag_x_per_s"], abs=1e-3)
    assert loaded.odometry.rotor_drag_x_per_s == EstimatorParams.load().odometry.rotor_drag_x_per_s
    rotor_out = tmp_path / "rotor.yaml"
    rotor = json.loads(run("fit-drag", *map(str, truth_logs), "--model", "rotor_plane", "--out", str(rotor_out), "--json").stdout)
    assert rotor["model"] == "rotor_plane" and 0.3 <= rotor["drag_x_per_s"] <= 1.0 and rotor["drag_x_per_s"] != fit["drag_x_per_s"]
    rotor_loaded = EstimatorParams.load(rotor_out).odometry
    assert rotor_loaded.rotor_drag_x_per_s == pytest.approx(rotor["drag_x_per_s"], abs=1e-3) and rotor_loaded.drag_x_per_s == EstimatorParams.load().odometry.drag_x_per_s
    again = run("fit-drag", *map(str, truth_logs), "--out", str(out))
    assert again.returncode == 2 and "never overwrites" in again.stderr and "Traceback" not in again.stderr
    truth = json.loads(run("fit-drag", *map(str, truth_logs), "--objective", "truth", "--json").stdout)
    assert truth["rms_error_m"] < fit["rms_error_m"]


def test_odometry_comparison_table_json_and_plot(truth_logs, tmp_path):
    png = tmp_path / "odo.png"
    res = run("odometry", *map(str, truth_logs), "--plot", str(png), "--json")
    assert res.returncode == 0, res.stderr
    r = json.loads(res.stdout)
    assert png.stat().st_size > 1000
    for m in ("inertial", "flat_body", "alpha"):
        assert r["window_error"][m]["n"] >= 2
    # over whole flights the drag model bounds the drift the accelerometer alone accumulates
    assert r["accumulated_error"]["alpha"]["mean_m"] < r["accumulated_error"]["inertial"]["mean_m"]
    table = run("odometry", *map(str, truth_logs)).stdout
    assert "alpha" in table and "flat_body" in table


def test_bad_logs_and_options_exit_2(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not a log")
    for args in (("fit-drag", str(bad)), ("odometry", str(tmp_path / "missing.mcap")),
                 ("fly", "--track", "demo", "--vision-latency", "soon"), ("fly", "--track", "demo", "--environment", "moon")):
        res = run(*args)
        assert res.returncode == 2, args
        assert "Traceback" not in res.stderr and res.stderr.count("\n") == 1, res.stderr


def test_vision_flight_logs_the_estimator_and_reports_gate_errors(tmp_path):
    log = tmp_path / "v.mcap"
    res = run("fly", "--track", "demo", "--seed", "1", "--log", str(log), "--json")
    assert res.returncode == 0, res.stderr
    s = json.loads(res.stdout)
    assert s["state_source"] == "vision" and len(s["estimate_error_at_gates_m"]) == s["gates_passed"]
    assert s["gatenet"] == {"model": str(DEFAULT_CPU_MODEL), "backend": "onnxruntime-cpu", "threads": 1}  # no GPU here: the int8 file
    assert f"GateNet {DEFAULT_CPU_MODEL} on onnxruntime-cpu" in res.stderr
    info = json.loads(run("log", "info", str(log), "--json").stdout)
    assert info["topics"]["/estimation/internals"] == info["topics"]["/control/command"]


def test_a_failing_pipeline_does_not_end_the_flight(monkeypatch):
    from racer.vision.pipeline import PerceptionPipeline

    def broken(self, *args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(PerceptionPipeline, "process", broken)
    trk = load_track("demo")
    r = fly_sim(trk, load_vehicle(), load_tuning("s5"), 1, state="vision", environment=environment("warehouse"), runtime=GateNetRuntime())
    s = r.summary()
    assert s["vision"]["reasons"].get("pipeline error (RuntimeError)", 0) > 50 and s["vision"]["measurements"] == 0
    assert s["end"] in ("finished", "crashed-gate", "missed-gate", "crashed-floor", "out-of-bounds", "timeout")
