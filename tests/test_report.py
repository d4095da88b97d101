"""Flight reports: a finished, a crashed and a killed flight's logs each give a page that says
how the run ended, with its plots; a real headless browser opens it where one is installed."""

import re
import shutil
from pathlib import Path
import subprocess
import sys

import pytest

pytest.importorskip("matplotlib")

from racer.control.tuning import load_tuning  # noqa: E402
from racer.flight.log import McapFlightLog  # noqa: E402
from racer.report import make_report  # noqa: E402
from racer.sim.vehicle import load_vehicle  # noqa: E402
from racer.simflight import fly_sim  # noqa: E402
from racer.track import load_track  # noqa: E402


def _flight(tmp_path, name, track, seed=0, **kw):
    path = tmp_path / f"{name}.mcap"
    log = McapFlightLog(path)
    log.attach("track.yaml", "application/yaml", Path(track.source).read_bytes())
    r = fly_sim(track, load_vehicle(), load_tuning("s5"), seed, log=log, **kw)
    log.close(r.summary())
    return path, r


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    demo = load_track("demo")
    done, r_done = _flight(tmp, "done", demo)
    assert r_done.finished
    from racer.campaigns.runner import perturbed_track
    import numpy as np

    crashed, r_crash = _flight(tmp, "crashed", demo, believed_track=perturbed_track(demo, np.random.default_rng(0), position_m=6.0))
    assert not r_crash.finished  # on ground truth, flying to gates 6 m off
    return tmp, done, crashed, r_crash


def test_a_finished_and_a_crashed_flight_each_say_so_with_their_plots(logs):
    tmp, done, crashed, r_crash = logs
    page = make_report(done, tmp / "done-report")
    text = page.read_text()
    assert '<h1 id="verdict">FINISHED</h1>' in text and "lap / bound" in text
    for png in ("top_view.png", "speed.png", "states.png"):
        assert (tmp / "done-report" / png).stat().st_size > 5000 and f'src="{png}"' in text
    page = make_report(crashed, tmp / "crashed-report")
    text = page.read_text()
    assert f"DID NOT FINISH: {r_crash.end.value}" in text and r_crash.end_detail.split(":")[0] in text
    with pytest.raises(Exception, match="exists|already"):
        make_report(done, tmp / "done-report")  # never over a page


def test_a_killed_flight_s_cut_log_still_reports(logs, tmp_path):
    _, done, _, _ = logs
    cut = tmp_path / "cut.mcap"
    data = done.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    page = make_report(cut, tmp_path / "cut-report")
    text = page.read_text()
    assert "cut off" in text and (tmp_path / "cut-report" / "top_view.png").exists()
    res = subprocess.run([sys.executable, "-m", "racer", "report", str(tmp_path / "nosuch.mcap")], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "no such log" in res.stderr


def _browser() -> str | None:
    """A headless Chromium: a system one, or the private copy `scripts/dev test` unpacks beside
    the environment's Python (.venv/bin/chromium-headless-shell)."""
    for name in ("chromium", "chromium-browser", "chromium-headless-shell"):
        if found := shutil.which(name):
            return found
    own = Path(sys.executable).parent / "chromium-headless-shell"
    return str(own) if own.exists() else None


def _headless(browser: str, page: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=5000", *args, page.as_uri()],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(_browser() is None, reason="no headless browser installed (scripts/dev test unpacks one on Debian)")
def test_a_real_headless_browser_renders_the_page(logs, tmp_path):
    import cv2

    _, done, _, _ = logs
    browser = _browser()
    page = make_report(done, tmp_path / "r")
    dom = _headless(browser, page, "--dump-dom")
    assert 'id="verdict">FINISHED' in dom.stdout and dom.stdout.count("<img") >= 3, dom.stderr[-500:]
    # every plot decoded: a copy of the page beside it writes each image's decoded width into the DOM
    probe = page.with_name("probe.html")
    script = "<script>onload=()=>document.body.dataset.widths=[...document.images].map(i=>i.naturalWidth).join(' ')</script>"
    probe.write_text(page.read_text().replace("</body>", script + "</body>"))
    widths = re.search(r'data-widths="([0-9 ]*)"', _headless(browser, probe, "--dump-dom").stdout)
    assert widths and len(widths[1].split()) >= 3 and all(int(w) >= 400 for w in widths[1].split()), widths
    shot = tmp_path / "shot.png"
    res = _headless(browser, page, f"--screenshot={shot}", "--window-size=1000,3000")
    img = cv2.imread(str(shot))
    assert img is not None and img.shape[:2] == (3000, 1000), res.stderr[-500:]
    assert ((img.max(axis=2).astype(int) - img.min(axis=2)) > 60).sum() > 5000  # the plots' coloured lines, drawn


def test_a_report_never_writes_over_a_file_of_someone_else_s(logs, tmp_path):
    _, done, _, _ = logs
    out = tmp_path / "mine"
    out.mkdir()
    (out / "top_view.png").write_bytes(b"my picture")
    with pytest.raises(Exception, match="exists|already"):
        make_report(done, out)
    assert (out / "top_view.png").read_bytes() == b"my picture" and not (out / "index.html").exists()


def test_the_perception_table_counts_what_the_log_s_records_say():
    from racer.report import perception_facts

    vision = [{"detected_bits": 0xFF, "accepted_bits": 0x7F, "corrected_bits": 0x01}, {"detected_bits": 0, "accepted_bits": 0, "corrected_bits": 0}]
    fixes = [{"dropped_corner": 5, "buffered": True}, {"dropped_corner": None, "buffered": True}, {"buffered": False}]  # the last: a log from before the field
    rows = dict(perception_facts(vision, fixes, [], {"gate_prior": {"misplaced": 2}}))
    assert rows["frames"] == "2" and rows["frames with a gate found"] == "1"
    assert rows["corners found by snake-gate"] == "8" and rows["rejected by the gate-prior"] == "1" and rows["corrected by the gate-prior"] == "1"
    assert rows["PnP fixes"] == "3" and rows["fixes with a wrong corner left out"] == "1" and rows["fixes into the MHE"] == "2"
    assert rows["gate-prior misplaced"] == "2" and "gate-prior recoveries" not in rows
