"""Campaigns: intervals, perturbed maps and calibrations, and a reduced campaign on ground
truth that writes its runs as it goes, resumes without flying a run twice, and records a run
that cannot fly as a failure."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from racer.camera import load_camera_set
from racer.campaigns import runner
from racer.campaigns.definitions import CAMPAIGNS, Campaign, Setting
from racer.campaigns.runner import CampaignSpec, perturbed_cameras, perturbed_track, read_runs, run_campaign, run_key, summarize
from racer.campaigns.stats import bootstrap_mean, wilson
from racer.errors import ConfigError
from racer.track import load_track


def test_wilson_matches_its_closed_form_and_bounds():
    lo, hi = wilson(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    lo, hi = wilson(10, 10)
    assert lo == pytest.approx(0.7225, abs=1e-4) and hi == pytest.approx(1.0)
    assert wilson(0, 16)[0] == 0.0 and wilson(16, 16)[1] == 1.0 and wilson(0, 0) == (0.0, 1.0)
    assert all(wilson(0, n)[0] == 0.0 for n in range(1, 200))  # never a hair above 0 (a plot's error bar went negative)
    assert wilson(16, 16)[0] > wilson(10, 10)[0]  # more runs, a tighter interval
    with pytest.raises(ValueError):
        wilson(11, 10)


def test_bootstrap_is_seeded_and_brackets_the_mean():
    x = [6.1, 6.4, 5.9, 7.0, 6.6, float("nan"), None]
    m, lo, hi = bootstrap_mean(x, seed=3)
    assert m == pytest.approx(np.mean([6.1, 6.4, 5.9, 7.0, 6.6]))
    assert lo < m < hi and hi - lo < 1.0
    assert bootstrap_mean(x, seed=3) == (m, lo, hi)
    assert bootstrap_mean([None, float("inf")]) is None and bootstrap_mean([2.0]) == (2.0, 2.0, 2.0)


def test_perturbed_maps_and_calibrations_stay_within_their_bounds():
    trk = load_track("austin")
    a = perturbed_track(trk, np.random.default_rng([3, 1]), position_m=3.0, yaw_deg=20.0, podium_m=1.0)
    b = perturbed_track(trk, np.random.default_rng([3, 1]), position_m=3.0, yaw_deg=20.0, podium_m=1.0)
    assert all(np.array_equal(g.center_ned_m, h.center_ned_m) for g, h in zip(a.gates, b.gates))  # seeded
    moved = np.array([g.center_ned_m - t.center_ned_m for g, t in zip(a.gates, trk.gates)])
    assert np.abs(moved[:, :2]).max() <= 3.0 and np.abs(moved[:, :2]).max() > 0.5 and not moved[:, 2].any()
    turned = [abs((g.yaw_rad - t.yaw_rad + math.pi) % (2 * math.pi) - math.pi) for g, t in zip(a.gates, trk.gates)]
    assert max(turned) <= math.radians(20) + 1e-9 and max(turned) > math.radians(2)
    assert np.linalg.norm(a.podium_ned_m - trk.podium_ned_m) == pytest.approx(1.0)
    assert all(np.allclose(g.world_from_gate @ g.world_from_gate.T, np.eye(3)) for g in a.gates)
    assert a.gate_position_error_m == 3.0 and trk.gate_position_error_m == 0.0  # the believed map declares its errors
    assert a.gate_yaw_error_deg == 20.0 and trk.gate_yaw_error_deg == 0.0
    cams = load_camera_set()
    c = perturbed_cameras(cams, focal_scale=1.1, yaw_deg=10.0)
    for new, old in zip(c.cameras, cams.cameras):
        assert new.fx_px == pytest.approx(1.1 * old.fx_px) and new.lens[0] == new.fx_px
        axis_new, axis_old = new.body_from_camera[:, 2], old.body_from_camera[:, 2]  # the optical axis in the body
        yaw = math.atan2(axis_new[1], axis_new[0]) - math.atan2(axis_old[1], axis_old[0])
        assert math.degrees(yaw) == pytest.approx(10.0)


@pytest.fixture()
def small(monkeypatch):
    """Two settings on the demo track, and one whose tuning does not exist (it must fail, recorded)."""
    c = Campaign("small", "a test", (Setting("S.5", {"tuning": "s5"}), Setting("S.3", {"tuning": "s3"}), Setting("broken", {"tuning": "nosuch"})))
    monkeypatch.setitem(CAMPAIGNS, "small", c)
    return c


def test_a_campaign_writes_as_it_goes_resumes_and_records_failures(small, tmp_path):
    spec = CampaignSpec("small", 2, "demo", "truth", seed=5)
    seen = []
    records = run_campaign(spec, tmp_path, workers=2, progress=lambda rec, done, total, failed, eta: seen.append((done, total, failed)))
    assert len(records) == 6 and seen[-1] == (6, 6, 2)
    lines = read_runs(tmp_path / "runs.jsonl")
    assert sorted((r["setting"], r["run"]) for r in lines) == sorted((s, k) for s in ("S.5", "S.3", "broken") for k in range(2))
    assert all(r["seed"] == 5 + r["run"] for r in lines)
    broken = [r for r in lines if r["setting"] == "broken"]
    assert all(r["end"] == "error" and not r["finished"] and "nosuch" in r["end_detail"] for r in broken)
    rows = {r["setting"]: r for r in summarize(small, records, 2)}
    assert rows["S.5"]["finished"] == 2 and rows["S.5"]["mean_speed_mps"][0] > 3.0 and rows["broken"]["errors"] == 2
    # the same seeds in every setting: S.5 run k is the same flight in a second campaign
    again = run_campaign(spec, tmp_path / "again", workers=1)
    key = {(r["setting"], r["run"]): r.get("lap_time_s") for r in again}
    assert all(key[(r["setting"], r["run"])] == r.get("lap_time_s") for r in lines)

    # resume: nothing flies twice; a line cut by a kill is flown again, and the file stays whole
    assert len(run_campaign(spec, tmp_path, workers=2, resume=True)) == 6
    text = (tmp_path / "runs.jsonl").read_text().splitlines()
    cut = "\n".join(text[:-1]) + "\n" + text[-1][: len(text[-1]) // 2]
    (tmp_path / "runs.jsonl").write_text(cut)
    flown = []
    records = run_campaign(spec, tmp_path, workers=1, resume=True, progress=lambda rec, *a: flown.append(rec))
    assert len(flown) == 1 and len(records) == 6
    assert all(json.loads(line) for line in (tmp_path / "runs.jsonl").read_text().splitlines() if line.strip() and "{" == line[0] and line.endswith("}"))
    assert len(read_runs(tmp_path / "runs.jsonl")) == 6
    with pytest.raises(Exception, match="--resume"):
        run_campaign(spec, tmp_path, workers=1)
    with pytest.raises(Exception, match="same campaign"):
        run_campaign(CampaignSpec("small", 3, "demo", "truth", seed=5), tmp_path, workers=1, resume=True)


def test_a_folder_takes_one_campaign_at_a_time_and_a_resume_notices_an_edited_track(small, tmp_path):
    import fcntl
    import shutil

    track = tmp_path / "line.yaml"
    shutil.copy(load_track("demo").source, track)
    spec = CampaignSpec("small", 1, str(track), "truth", seed=5)
    out = tmp_path / "c"
    out.mkdir()
    with open(out / ".lock", "a") as held:  # another campaign writing into the folder
        fcntl.flock(held.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(ConfigError, match="another racer campaign"):
            run_campaign(spec, out, workers=1)
        fcntl.flock(held.fileno(), fcntl.LOCK_UN)
    assert not (out / "campaign.json").exists()  # refused before anything was written
    assert len(run_campaign(spec, out, workers=1)) == 3
    assert len(run_campaign(spec, out, workers=1, resume=True)) == 3  # the same file: resumes
    track.write_text(track.read_text().replace("name: demo", "name: demo2"))
    with pytest.raises(ConfigError, match="changed since this campaign began"):
        run_campaign(spec, out, workers=1, resume=True)


def test_the_progress_bar_counts_runs_failures_and_time_left():
    from racer.campaigns.runner import progress_bar

    assert progress_bar(3, 12, 1, 90.0, width=12) == "[###.........] 3/12 runs · 1 failed · 1.5 min left"
    assert progress_bar(12, 12, 0, 0.0, width=12) == "[############] 12/12 runs · 0 failed · done"


def test_the_campaign_command_writes_its_table_and_refuses_what_cannot_be(tmp_path):
    racer = [sys.executable, "-m", "racer", "campaign"]
    res = subprocess.run([*racer, "latency", "--state", "truth", "--out", str(tmp_path / "x")], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "needs --state vision" in res.stderr and "Traceback" not in res.stderr
    res = subprocess.run([*racer, "controller", "--track", "nosuch", "--out", str(tmp_path / "y")], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "nosuch" in res.stderr and "Traceback" not in res.stderr
    out = tmp_path / "c"
    res = subprocess.run([*racer, "controller", "--runs", "1", "--track", "demo", "--state", "truth", "--workers", "2", "--out", str(out), "--json"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    table = json.loads(res.stdout)
    assert [r["setting"] for r in table["settings"]] == ["S.1", "S.2", "S.3", "S.4", "S.5"]
    assert all(r["runs"] == 1 for r in table["settings"]) and "[5/5]" in res.stderr
    assert (out / "plot.png").stat().st_size > 5000
    md = (out / "table.md").read_text()
    assert "| S.5 |" in md and "10/10, 5.4 m/s mean" in md


def test_the_mask_can_be_eroded_and_dilated_for_the_calibration_study():
    from racer.vision.pipeline import PerceptionPipeline

    class Square:  # a fake network: a square gate frame in the middle of the crop
        input_size_px, config = 160, None

        def infer(self, x):
            p = np.zeros((160, 160), np.float32)  # as GateNetRuntime.infer gives it
            p[40:120, 40:120] = 1.0
            p[60:100, 60:100] = 0.0
            return p

    cam = load_camera_set().active("right")
    frame = np.zeros((720, 1200, 3), np.uint8)
    counts = {}
    for px in (-2, 0, 2):
        pipe = PerceptionPipeline(Square(), cam, mask_px=px)
        r = pipe.process(frame, 0.0, load_track("demo").gates[0], (0.0, 0.0, 0.0), np.zeros(3))
        counts[px] = int(np.count_nonzero(r.mask >= 128))
    assert counts[-2] < counts[0] < counts[2]
    # 2 px off every edge of the frame's band (8 edges of about 180 px on the 360 px mask)
    assert counts[2] - counts[0] == pytest.approx(8 * 2 * 180, rel=0.25)
    assert runner.TABLE_FILE == "table.md"


@pytest.mark.parametrize("kind", ["slalom", "hairpin", "s-curve", "climb", "random"])
def test_generated_tracks_are_valid_and_keep_their_bounds(kind):
    from racer.track import track_from_text
    from racer.trackgen import generate

    for seed in range(4):
        text = generate(kind, 9, seed)
        assert text == generate(kind, 9, seed)  # the same seed, the same track
        trk = track_from_text(text, kind)
        assert len(trk.gates) == 9
        pts = np.array([trk.podium_ned_m] + [g.center_ned_m for g in trk.gates])
        legs = np.linalg.norm(np.diff(pts[:, :2], axis=0), axis=1)
        assert legs.min() >= 6.0 - 1e-6 and legs.max() <= 15.0 + 1e-6
        for a, b in zip(trk.gates, trk.gates[1:]):
            step = abs((math.degrees(b.yaw_rad - a.yaw_rad) + 180) % 360 - 180)
            assert step <= 120.0 + 0.1
            to_next = b.center_ned_m - a.center_ned_m
            bearing = abs((math.degrees(math.atan2(to_next[1], to_next[0])) - math.degrees(a.yaw_rad) + 180) % 360 - 180)
            assert bearing <= 60.0 + 0.1  # the next gate is in view through this one
            assert abs(b.center_ned_m[2] - a.center_ned_m[2]) <= 1.5 + 0.01
    if kind == "slalom":  # the offsets from the line alternate
        lateral = np.array([g.center_ned_m[1] for g in trk.gates[1:]])
        assert (np.sign(np.diff(lateral)[:-1]) != np.sign(np.diff(lateral)[1:])).all()
    if kind == "hairpin":  # out and back: the last gate is flown the other way
        assert abs(abs(math.degrees(trk.gates[-1].yaw_rad - trk.gates[0].yaw_rad)) - 180) < 30


def test_track_generate_writes_a_file_it_never_overwrites(tmp_path):
    out = tmp_path / "t.yaml"
    racer = [sys.executable, "-m", "racer"]
    res = subprocess.run([*racer, "track", "generate", "--kind", "s-curve", "--gates", "6", "--seed", "3", "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and out.exists(), res.stderr
    assert load_track(out).name == "s-curve-6-s3"
    res = subprocess.run([*racer, "track", "generate", "--kind", "s-curve", "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    res = subprocess.run([*racer, "track", "generate", "--kind", "spiral"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "spiral" in res.stderr


def test_the_lap_bound_is_exact_on_a_straight_line_and_below_every_lap(tmp_path, monkeypatch):
    from racer.bound import bound_lap_s, lap_bound, lap_over_bound
    from racer.sim.vehicle import load_vehicle
    from racer.simflight import fly_sim
    from racer.control.tuning import load_tuning
    from racer.track import track_from_text

    veh = load_vehicle()
    one = track_from_text("name: line\ngate: {inner_size_m: 2.4, outer_size_m: 3.3, depth_m: 0.2}\npodium: {position_ned_m: [0, 0, -0.1], yaw_deg: 0}\n"
                          "altitude_m: 1.75\ngates:\n  - {name: g1, position_ned_m: [30, 0, -1.75], yaw_deg: 0}\n", "line")
    b = lap_bound(one, veh, drag=False)
    g = 9.80665
    t_over_m = 4 * 10.7656 / 3.0

    def straight_s(start, end):  # from rest along one line at the most thrust along it
        seg = end - start
        L = np.linalg.norm(seg)
        ug = seg[2] / L * g
        return L, math.sqrt(2 * L / (ug + math.sqrt(ug * ug - g * g + t_over_m * t_over_m)))

    # the floor: from the podium's jitter square's nearest point (0.3 m ahead) straight to the
    # opening's lowest edge; the bound: the same line to the lowest crossing with the arms clear
    start = one.podium_ned_m + np.array([0.3, 0.0, 0.0])
    floor_m, floor_s = straight_s(start, np.array([30.0, 0.0, -1.75 + 1.2]))
    assert b.floor_path_m == pytest.approx(floor_m, abs=1e-3)
    assert b.floor_s == pytest.approx(floor_s, rel=1e-4)
    lap_m, lap_s = straight_s(start, np.array([30.0, 0.0, -1.75 + 1.2 - 0.35]))
    assert b.path_m == pytest.approx(lap_m, abs=0.01)
    assert b.lap_s == pytest.approx(lap_s, rel=1e-3)  # the search finds the straight line
    assert b.accel_horizontal_mps2 == pytest.approx(math.sqrt(t_over_m**2 - g * g))
    assert lap_bound(one, veh).lap_s > b.lap_s  # drag only slows it
    austin = load_track("austin")
    ab = lap_bound(austin, veh)
    assert ab.floor_s < ab.lap_s < austin.length_m / 9.19  # turning is charged, still faster than the championship run's top speed
    assert ab.lap_s > 1.1 * ab.floor_s
    for seed in range(3):
        r = fly_sim(austin, veh, load_tuning("s5"), seed)
        assert r.finished and r.lap_time_s > ab.lap_s
    import racer.bound

    monkeypatch.setenv("RACER_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(racer.bound, "_MEMO", {})
    assert bound_lap_s(austin, veh) == pytest.approx(ab.lap_s)
    (cached,) = (tmp_path / "bounds").glob("*.json")  # remembered on disk
    assert lap_over_bound(2 * ab.lap_s, austin, veh) == pytest.approx(2.0)
    cached.write_text('{"lap_s": 1.0}')  # read back from disk, not computed again
    monkeypatch.setattr(racer.bound, "_MEMO", {})
    assert bound_lap_s(austin, veh) == 1.0
    for bad in ("{not json", '{"lap_s": -3}', '{"lap_s": "NaN"}', "[]"):  # a broken cache: computed again, never an error
        cached.write_text(bad)
        monkeypatch.setattr(racer.bound, "_MEMO", {})
        assert bound_lap_s(austin, veh) == pytest.approx(ab.lap_s)
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    monkeypatch.setenv("RACER_CACHE_DIR", str(blocked / "sub"))  # under a file: no folder can be made there, even by root
    monkeypatch.setattr(racer.bound, "_MEMO", {})
    assert bound_lap_s(one, veh) == pytest.approx(lap_bound(one, veh).lap_s)  # a cache that cannot be written: passed over
    thin = track_from_text("name: high\ngate: {inner_size_m: 2.4, outer_size_m: 3.3, depth_m: 0.2}\npodium: {position_ned_m: [0, 0, -0.1], yaw_deg: 0}\n"
                           "altitude_m: 1.75\ndensity_altitude_m: 4500\ngates:\n  - {name: g1, position_ned_m: [30, 0, -1.75], yaw_deg: 0}\n", "high")
    with pytest.raises(ConfigError, match="density_altitude_m"):
        lap_bound(thin, veh)  # a track so high the drone cannot lift off: a clear error


def test_the_odometry_campaign_logs_each_run_and_compares_the_models(tmp_path):
    from racer.campaigns.runner import log_path, odometry_table

    spec = CampaignSpec("odometry", 1, "demo", "truth", seed=2)
    records = run_campaign(spec, tmp_path, workers=1)
    assert len(records) == 1 and log_path(tmp_path, "flights", 2).exists()
    report, md = odometry_table(tmp_path, records)
    assert report["flights"] == 1 and "| alpha |" in md
    acc = report["accumulated_error"]
    # integrated from the podium, inertial-only drifts furthest (paper Fig. 3B)
    assert acc["inertial"]["n"] > 0 and acc["inertial"]["mean_m"] > acc["alpha"]["mean_m"]


def test_a_campaign_on_a_local_ray_gives_the_runs_the_pool_gives(small, tmp_path):
    pytest.importorskip("ray")
    spec = CampaignSpec("small", 2, "demo", "truth", seed=5)
    pool = {run_key(r): r.get("lap_time_s") for r in run_campaign(spec, tmp_path / "pool", workers=2)}
    with pytest.raises(ConfigError, match="no Ray cluster"):
        run_campaign(spec, tmp_path / "nowhere", workers=1, backend="ray", address="127.0.0.1:9")
    with pytest.raises(ConfigError, match="expected host:port"):
        run_campaign(spec, tmp_path / "nowhere", workers=1, backend="ray", address="head-node")
    assert not (tmp_path / "nowhere").exists()  # a bad address leaves no folder behind
    on_ray = run_campaign(spec, tmp_path / "ray", workers=2, backend="ray")  # starts a local Ray of 2 CPUs, and stops it
    assert {run_key(r): r.get("lap_time_s") for r in on_ray} == pool
    assert sum(r["end"] == "error" for r in on_ray) == 2 and len(read_runs(tmp_path / "ray" / "runs.jsonl")) == 6


def fake_run(spec, setting, run):
    """A worker's run for the pool test: run 1 of "dies" kills its process."""
    import os
    import time

    if setting["name"] == "dies" and run == 1:
        os._exit(3)
    time.sleep(0.3)
    return {"setting": setting["name"], "run": run, "seed": spec["seed"] + run, "finished": True, "end": "finished"}


def test_a_worker_that_dies_fails_its_own_run_only():
    from racer.campaigns.runner import _pool_runs

    todo = [(Setting(n), k) for n in ("ok", "dies") for k in range(3)]
    got = []
    _pool_runs(todo, {"seed": 10}, 2, got.append, fn=fake_run)
    by = {run_key(r): r for r in got}
    assert len(got) == 6 and set(by) == {(n, k) for n in ("ok", "dies") for k in range(3)}  # each once
    assert [k for k, r in by.items() if not r["finished"]] == [("dies", 1)]
    assert "died" in by[("dies", 1)]["end_detail"]


def test_a_last_line_without_its_newline_is_kept(small, tmp_path):
    spec = CampaignSpec("small", 1, "demo", "truth", seed=5)
    run_campaign(spec, tmp_path, workers=1)
    path = tmp_path / "runs.jsonl"
    path.write_bytes(path.read_bytes().rstrip(b"\n"))  # whole records, the last one unterminated
    flown = []
    records = run_campaign(spec, tmp_path, workers=1, resume=True, progress=lambda rec, *a: flown.append(rec))
    assert flown == [] and len(records) == 3 and len(read_runs(path)) == 3 and path.read_bytes().endswith(b"}\n")


def test_a_campaign_never_writes_over_a_table_or_through_a_link(small, tmp_path):
    spec = CampaignSpec("small", 1, "demo", "truth", seed=5)
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "table.md").write_text("my notes")
    with pytest.raises(Exception, match="exists|already"):
        run_campaign(spec, tmp_path / "a", workers=1)
    assert (tmp_path / "a" / "table.md").read_text() == "my notes" and not (tmp_path / "a" / "runs.jsonl").exists()
    from racer.campaigns.runner import replace_output

    keep = tmp_path / "keep.yaml"
    keep.write_text("mine")
    (tmp_path / "plot.png").symlink_to(keep)
    with pytest.raises(Exception, match="symbolic link"):
        replace_output(tmp_path / "plot.png", lambda p: p.write_bytes(b"png"))
    assert keep.read_text() == "mine"
