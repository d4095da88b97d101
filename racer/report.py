"""Flight reports: `racer report LOG [--out DIR]` writes DIR/index.html and its PNG plots.

From the log alone (complete, crashed or cut by a kill): the run's end and its figures at the
top, so a page says at a glance why a run was fast or failed; then a top view of the believed
and true gates with the true and estimated paths (paper Figs. 5, 6A), speed along the track
(Fig. 6B), commands against the estimate, velocity and position over time (Fig. S4), the
threads' timings (Fig. S5), perception statistics (reasons, PnP residuals, the gate-prior's
accepted, rejected and corrected corners, the MHE's inliers) and the failsafe events.
"""

from __future__ import annotations

import html
import math
from collections import Counter
from pathlib import Path

import numpy as np

from racer.errors import LogError
from racer.flight.logread import attachment, log_info, read_topics
from racer.outputs import new_file

PLOTS = ("top_view.png", "speed.png", "states.png", "threads.png", "perception.png")
TOPICS = ["/truth/state", "/control/state_used", "/control/command", "/race/gate_passage", "/race/summary", "/vision/result",
          "/vision/fix", "/failsafe/event", "/flight/threads", "/estimation/internals"]


def _gates(path: Path, name: str):  # noqa: ANN202 - a Track or None
    from racer.track import track_from_text

    data = attachment(path, name)
    if data is None:
        return None
    try:
        return track_from_text(data.decode("utf-8", "replace"), f"{path}:{name}")
    except Exception:  # noqa: BLE001 - a report draws what it can
        return None


def _arr(records: list[dict], key: str) -> np.ndarray:
    rows = [r[key] for r in records if r.get(key) is not None]
    return np.array(rows, dtype=float) if rows else np.zeros((0,))


def make_report(log: Path, out_dir: Path) -> Path:
    """Writes the report; returns the page's path. Refuses to write over an existing page."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log, out_dir = Path(log), Path(out_dir)
    info = log_info(log)
    d = read_topics(log, TOPICS)
    truth, est, cmd = d["/truth/state"], d["/control/state_used"], d["/control/command"]
    if not truth and not est:
        raise LogError(f"{log}: no truth and no estimate in it: nothing to draw")
    page = out_dir / "index.html"
    for name in ("index.html", *PLOTS):  # every file it may write: checked before any is
        new_file(out_dir / name, command="racer report")
    true_track, believed = _gates(log, "track.yaml"), _gates(log, "map.yaml")
    believed = believed or true_track
    summary = d["/race/summary"][-1] if d["/race/summary"] else {}
    pngs: list[tuple[str, str]] = []

    def save(fig, name: str, caption: str) -> None:  # noqa: ANN001
        fig.tight_layout()
        fig.savefig(out_dir / name, dpi=90)
        plt.close(fig)
        pngs.append((name, caption))

    tp, ep = _arr(truth, "position_ned_m"), _arr(est, "position_ned_m")
    tt, et = _arr(truth, "t_s"), _arr(est, "t_s")
    # 1. top view (north up, east right)
    fig, ax = plt.subplots(figsize=(7, 6))
    for trk, colour, label in ((believed, "tab:blue", "believed gates"), (true_track if believed is not true_track else None, "tab:orange", "true gates")):
        if trk is None:
            continue
        for g in trk.gates:
            half = g.outer_size_m / 2
            y = g.world_from_gate[:, 1]
            a, b = g.center_ned_m - half * y, g.center_ned_m + half * y
            ax.plot([a[1], b[1]], [a[0], b[0]], color=colour, lw=3, label=label)
            ax.annotate(g.name, (g.center_ned_m[1], g.center_ned_m[0]), fontsize=7, color=colour)
            label = None
    if len(tp):
        ax.plot(tp[:, 1], tp[:, 0], color="k", lw=1, label="true path")
    if len(ep):
        ok = np.isfinite(ep).all(axis=1)
        ax.plot(ep[ok, 1], ep[ok, 0], color="tab:green", lw=1, ls="--", label="estimated path")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal")
    ax.legend(fontsize=7)
    save(fig, "top_view.png", "Top view: believed and true gates, true and estimated paths (paper Figs. 5, 6A)")
    # 2. speed along the track
    if len(tp):
        tv = _arr(truth, "velocity_ned_mps")
        dist = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(tp, axis=0), axis=1))])
        fig, ax = plt.subplots(figsize=(8, 3))
        ax.plot(dist, np.linalg.norm(tv, axis=1), color="k")
        for p in d["/race/gate_passage"]:
            k = int(np.clip(np.searchsorted(tt, p["t_s"]), 0, len(dist) - 1))
            ax.axvline(dist[k], color="tab:orange", lw=0.8)
            ax.annotate(p.get("gate_name", ""), (dist[k], 0.2), fontsize=7)
        ax.set_xlabel("distance flown (m)")
        ax.set_ylabel("speed (m/s)")
        save(fig, "speed.png", "Speed along the track, gate passages marked (paper Fig. 6B)")
    # 3. commands against the estimate, velocity and position (Fig. S4)
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    if cmd:
        ct = _arr(cmd, "t_s")
        for key, label in (("roll_rate_radps", "roll"), ("pitch_rate_radps", "pitch"), ("yaw_rate_radps", "yaw")):
            axes[0].plot(ct, _arr(cmd, key), lw=0.8, label=f"{label} rate cmd")
        axes[0].plot(ct, _arr(cmd, "throttle_frac"), lw=0.8, color="k", label="throttle")
        axes[0].legend(fontsize=6, ncol=4)
        axes[0].set_ylabel("rad/s, fraction")
    ev = _arr(est, "velocity_ned_mps")
    for k, axis in enumerate("NED"):
        if len(tt):
            axes[1].plot(tt, _arr(truth, "velocity_ned_mps")[:, k], lw=0.8, label=f"v{axis} true")
            axes[2].plot(tt, tp[:, k], lw=0.8, label=f"{axis} true")
        if len(et):
            axes[1].plot(et, ev[:, k], lw=0.8, ls="--", label=f"v{axis} estimate")
            axes[2].plot(et, ep[:, k], lw=0.8, ls="--", label=f"{axis} estimate")
    axes[1].set_ylabel("velocity (m/s)")
    axes[2].set_ylabel("position (m)")
    axes[2].set_xlabel("flight time (s)")
    for a in axes[1:]:
        a.legend(fontsize=6, ncol=3)
    save(fig, "states.png", "Commands, and the estimate against the truth: velocity and position (paper Fig. S4)")
    # 4. thread timings (real time)
    threads = d["/flight/threads"]
    if threads:
        by: dict[str, list[float]] = {}
        for r in threads:
            by.setdefault(r["thread"], []).extend(x for x in r.get("processing_ms", []) if x is not None)
        fig, ax = plt.subplots(figsize=(8, 3))
        for name, xs in sorted(by.items()):
            if xs:
                ax.hist(xs, bins=50, histtype="step", label=f"{name} (n {len(xs)})")
        ax.set_xlabel("processing time (ms)")
        ax.set_yscale("log")
        ax.legend(fontsize=7)
        save(fig, "threads.png", "Processing time of each thread's inputs (paper Fig. S5)")
    # 5. perception
    vision, fixes = d["/vision/result"], d["/vision/fix"]
    reasons = Counter(r.get("reason", "?") for r in vision)
    if vision:
        fig, axes = plt.subplots(2, 2, figsize=(10, 6))
        names = [k for k, _ in reasons.most_common(8)]
        axes[0, 0].barh(range(len(names)), [reasons[n] for n in names])
        axes[0, 0].set_yticks(range(len(names)), [n[:32] for n in names], fontsize=7)
        axes[0, 0].set_xlabel("frames")
        res = _arr(fixes, "residual_px")
        if len(res):
            axes[0, 1].hist(res[np.isfinite(res)], bins=40)
        axes[0, 1].set_xlabel("PnP residual (px)")
        _corner_plot(axes[1, 0], vision, d["/race/gate_passage"])
        _inlier_plot(axes[1, 1], d["/estimation/internals"], d["/race/gate_passage"])
        save(fig, "perception.png", "Perception: what each frame gave, the PnP fixes' residuals, the gate-prior's verdict on the corners "
                                    "and the MHE's inliers (gate passages dotted)")
    return _write_page(page, log, info, summary, d, reasons, pngs)


def _popcounts(records: list[dict], key: str) -> np.ndarray:
    return np.array([int(r.get(key) or 0).bit_count() for r in records], dtype=float)


def _smooth(x: np.ndarray, n: int = 10) -> np.ndarray:
    """Running mean over n frames (the per-frame counts jump between 0 and 8)."""
    if len(x) < n:
        return x
    return np.convolve(x, np.ones(n) / n, mode="same")


def _passages(ax, passages: list[dict]) -> None:  # noqa: ANN001 - a matplotlib Axes
    for p in passages:
        ax.axvline(p.get("t_s", 0.0), color="0.6", ls=":", lw=0.8)


def _corner_plot(ax, vision: list[dict], passages: list[dict]) -> None:  # noqa: ANN001 - a matplotlib Axes
    """Corners per frame: found by snake-gate, accepted by the gate-prior, replaced by it."""
    t = _arr(vision, "t_s")
    if "detected_bits" in vision[0]:  # logs before these fields have none to draw
        for key, label in (("detected_bits", "found"), ("accepted_bits", "accepted by the prior"), ("corrected_bits", "corrected by the prior")):
            ax.plot(t, _smooth(_popcounts(vision, key)), lw=0.9, label=label)
        ax.legend(fontsize=7)
    _passages(ax, passages)
    ax.set_xlabel("flight time (s)")
    ax.set_ylabel("corners a frame (of 8; 10-frame mean)")


def _inlier_plot(ax, internals: list[dict], passages: list[dict]) -> None:  # noqa: ANN001 - a matplotlib Axes
    """The MHE fit's inliers against the fixes it used, per position axis."""
    t = np.array([r.get("t_s") or math.nan for r in internals], dtype=float)
    for axis in ("px", "py"):
        used = np.array([(r.get("correction") or {}).get(axis, {}).get("used", 0) for r in internals], dtype=float)
        inl = np.array([(r.get("correction") or {}).get(axis, {}).get("inliers", 0) for r in internals], dtype=float)
        line, = ax.plot(t, inl, lw=0.9, label=f"{axis} inliers")
        ax.plot(t, used, lw=0.6, ls="--", color=line.get_color(), label=f"{axis} fixes used")
    _passages(ax, passages)
    ax.legend(fontsize=7)
    ax.set_xlabel("flight time (s)")
    ax.set_ylabel("MHE fixes")


def perception_facts(vision: list[dict], fixes: list[dict], internals: list[dict], summary: dict) -> list[tuple[str, str]]:
    """The perception table's rows, counted from the log's records (so a cut log has them too);
    the gate-prior's misplaced and recovery counts come from the summary, when it was written."""
    found, accepted, corrected = (int(_popcounts(vision, k).sum()) for k in ("detected_bits", "accepted_bits", "corrected_bits"))
    rows = [("frames", str(len(vision))), ("frames with a gate found", str(sum(1 for r in vision if int(r.get("detected_bits") or 0)))),
            ("corners found by snake-gate", str(found)), ("accepted by the gate-prior", str(accepted)),
            ("rejected by the gate-prior", str(found - accepted)), ("corrected by the gate-prior", str(corrected))]
    prior = summary.get("gate_prior") or {}
    rows += [(f"gate-prior {k}", str(prior[k])) for k in ("misplaced", "recoveries") if k in prior]
    rows += [("PnP fixes", str(len(fixes))), ("fixes with a wrong corner left out", str(sum(1 for f in fixes if f.get("dropped_corner") is not None))),
             ("fixes into the MHE", str(sum(1 for f in fixes if f.get("buffered"))))]
    if internals:
        counts = internals[-1].get("counts") or {}
        rows += [(f"MHE {k[4:]}", str(counts[k])) for k in ("mhe_fits", "mhe_resets") if k in counts]
    return rows


def _write_page(page: Path, log: Path, info, summary: dict, d: dict, reasons: Counter, pngs: list[tuple[str, str]]) -> Path:  # noqa: ANN001
    finished = bool(summary.get("finished"))
    end = summary.get("end") or ("cut off (the log was not closed)" if info.truncated else "unknown")

    def fmt(v: object, unit: str = "") -> str:
        return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else (f"{v:.2f}{unit}" if isinstance(v, float) else f"{v}{unit}")

    head = "FINISHED" if finished else f"DID NOT FINISH: {end}"
    why = summary.get("end_detail") or ""
    facts = [("lap time", fmt(summary.get("lap_time_s"), " s")), ("lap / bound", fmt(summary.get("lap_over_bound"), "x")),
             ("gates", f"{summary.get('gates_passed', len(d['/race/gate_passage']))}/{summary.get('gates_total', '?')}"),
             ("mean speed", fmt(summary.get("mean_speed_mps"), " m/s")), ("top speed", fmt(summary.get("top_speed_mps"), " m/s")),
             ("state from", fmt(summary.get("state_source"))), ("duration in the log", fmt(info.duration_s, " s")),
             ("frames", str(sum(reasons.values()))), ("PnP fixes", str(len(d["/vision/fix"]))),
             ("failsafes", str(sum(1 for e in d["/failsafe/event"] if not e.get("cleared"))))]
    rows = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in facts)
    events = "".join(f"<tr><td>{e.get('t_s', 0):.2f} s</td><td>{html.escape(str(e.get('kind')))}</td><td>{html.escape(str(e.get('action')))}</td>"
                     f"<td>{html.escape(str(e.get('reason')))}</td></tr>" for e in d["/failsafe/event"])
    perception = ""
    if d["/vision/result"]:
        prow = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>"
                       for k, v in perception_facts(d["/vision/result"], d["/vision/fix"], d["/estimation/internals"], summary))
        perception = f"<h2>Perception</h2><table id='perception'>{prow}</table>"
    figs = "".join(f'<figure><img src="{html.escape(n)}" alt="{html.escape(c)}"><figcaption>{html.escape(c)}</figcaption></figure>' for n, c in pngs)
    colour = "#1a7f37" if finished else "#b42318"
    text = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>racer flight report: {html.escape(log.name)}</title>
<style>body{{font-family:sans-serif;max-width:1000px;margin:2em auto}} h1{{color:{colour}}} table{{border-collapse:collapse}}
th,td{{text-align:left;padding:2px 10px;border-bottom:1px solid #ddd}} img{{max-width:100%}} figure{{margin:1.5em 0}}</style></head>
<body><h1 id="verdict">{html.escape(head)}</h1><p id="why">{html.escape(why)}</p>
<p>{html.escape(str(log))}{" (cut off: read up to where it was cut)" if info.truncated else ""}</p>
<table id="facts">{rows}</table>
<h2>Failsafe events</h2>{"<table id='failsafes'><tr><th>t</th><th>kind</th><th>action</th><th>reason</th></tr>" + events + "</table>" if events else "<p>none</p>"}
{perception}
{figs}
</body></html>
"""
    page.write_text(text, encoding="utf-8")
    return page
