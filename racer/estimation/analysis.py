"""Odometry from flight logs: the drag-model identification (`racer fit-drag`) and the
comparison of inertial-only, drag-only ("flat-body"), fused ("alpha") and ours, fused with the
drag in the rotor plane ("rotor_plane"), odometry (`racer odometry`, the paper's Fig. 3).

Both integrate the horizontal odometry of `racer.estimation.odometry` from the logged IMU with
the attitude of the onboard complementary filter (what the drone itself would have: calibrated
at rest before the logged take-off, as the flight program does), for many parameter sets at
once: every candidate is one lane of numpy arrays, so a grid of a thousand drag values costs
one pass over the log. The rotor-plane model turns the velocity into the body frame with the
truth's vertical velocity where the log has it (the estimator: its altitude filter's), else 0.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from racer.errors import LogError
from racer.inputs import special
from racer.estimation.attitude import ComplementaryFilter, quat_from_accel
from racer.estimation.odometry import OdometryModel
from racer.estimation.params import EstimatorParams
from racer.geometry import euler_from_quat
from racer.track import Track

PREDICTION_WINDOW_S = 1.8  # paper Fig. 3A: 1.8 s of prediction before each gate


@dataclass
class FlightData:
    """What the odometry needs from one flight."""

    source: str
    track_name: str | None
    imu: np.ndarray  # (N, 7) t, accel, gyro
    truth_t_s: np.ndarray | None  # (M,)
    truth_pos_ned_m: np.ndarray | None  # (M, 3)
    truth_vel_ned_mps: np.ndarray | None
    truth_quat: np.ndarray | None  # (M, 4)
    passages: list[tuple[int, float]]  # (gate index, t_s)
    start_ned_m: np.ndarray
    start_yaw_rad: float
    takeoff_t_s: float | None = None  # the summary's: the IMU before it is the drone at rest on its podium
    calibrated_yaw_rad: float | None = None  # the heading the flight's calibration at rest took

    @property
    def has_truth(self) -> bool:
        return self.truth_t_s is not None and len(self.truth_t_s) > 0

    def truth_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        k = int(np.clip(np.searchsorted(self.truth_t_s, t_s), 0, len(self.truth_t_s) - 1))
        return self.truth_pos_ned_m[k], self.truth_vel_ned_mps[k]


def read_flight(path: Path) -> FlightData:
    """Reads the topics the odometry needs from a racer flight log (MCAP)."""
    from mcap.reader import make_reader

    imu, truth, passages, summary = [], [], [], {}
    if special(path):
        raise LogError(f"{path}: not a regular file (a pipe or a device would never end)")
    topic = ""
    try:
        with open(path, "rb") as f:
            for _schema, channel, message in make_reader(f).iter_messages(topics=["/sensors/imu", "/truth/state", "/race/gate_passage", "/race/summary"]):
                topic = channel.topic
                rec = json.loads(message.data)
                if topic == "/sensors/imu":
                    imu.append([_number(rec["t_s"]), *_numbers(rec["accel_body_mps2"], 3), *_numbers(rec["gyro_body_radps"], 3)])
                elif topic == "/truth/state":
                    truth.append([_number(rec["t_s"]), *_numbers(rec["position_ned_m"], 3), *_numbers(rec["velocity_ned_mps"], 3),
                                  *_numbers(rec["attitude_world_from_body"], 4)])
                elif topic == "/race/gate_passage":
                    passages.append((int(rec["gate_index"]), float(rec["t_s"])))
                elif not isinstance(rec, dict):
                    raise ValueError(f"a summary must be an object, found {type(rec).__name__}")
                else:
                    summary = rec
    except FileNotFoundError:
        raise LogError(f"{path}: no such log") from None
    except IsADirectoryError:
        raise LogError(f"{path}: is a folder, not a log") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise LogError(f"{path}: {topic}: a message is not what racer logs ({str(exc)[:120]})") from None
    except OSError as exc:
        raise LogError(f"{path}: cannot read ({exc.strerror})") from None
    except Exception as exc:  # noqa: BLE001 - mcap raises many kinds on a damaged file
        raise LogError(f"{path}: not a readable MCAP log ({exc.__class__.__name__}); if it was cut short, `racer log recover` writes a readable copy") from None
    # samples that are not numbers (an IMU fault, a damaged row) are skipped, as the estimator skips them
    imu_a = np.asarray(imu, dtype=float).reshape(-1, 7)
    imu_a = imu_a[np.isfinite(imu_a).all(axis=1)]
    if len(imu_a) < 10:
        raise LogError(f"{path}: /sensors/imu: expected IMU samples, found {len(imu_a)} usable of {len(imu)}")
    tr = np.asarray(truth, dtype=float).reshape(-1, 11) if truth else None
    if tr is not None:
        tr = tr[np.isfinite(tr).all(axis=1)]
        tr = tr if len(tr) else None
    if tr is not None:
        start, yaw = tr[0, 1:4], euler_from_quat(tr[0, 7:11])[2]
    else:
        start, yaw = np.zeros(3), 0.0
    cal = summary.get("calibration")
    cal_yaw = cal.get("yaw_rad") if isinstance(cal, dict) and cal.get("calibrated") is True else None
    return FlightData(str(path), summary.get("track"), imu_a, None if tr is None else tr[:, 0], None if tr is None else tr[:, 1:4],
                      None if tr is None else tr[:, 4:7], None if tr is None else tr[:, 7:11], passages, start, yaw,
                      _finite_or_none(summary.get("takeoff_t_s")), _finite_or_none(cal_yaw))


def _finite_or_none(v: object) -> float | None:
    """A summary's number, or None where it holds none (an older log, a damaged field)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return None
    return float(v)


def _number(v: object) -> float:
    """A logged number (null is how the log writes a non-finite one)."""
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TypeError(f"expected a number, found {type(v).__name__}")
    return float(v)


def _numbers(v: object, n: int) -> list[float]:
    if not isinstance(v, list) or len(v) != n:
        raise ValueError(f"expected {n} numbers, found {str(v)[:40]}")
    return [_number(x) for x in v]


def attitude_track(data: FlightData, params: EstimatorParams) -> np.ndarray:
    """Rows of R_W_B (N, 3, 3) of the complementary filter over the log's IMU samples. With
    10 or more samples before the logged take-off, calibrated on them as the flight program's
    estimator is (StateEstimator.calibrate_at_rest: the mean gyroscope reading is the bias, the
    mean specific force the tilt), and held there until take-off; else from the first sample."""
    imu = data.imu
    rest = int(np.searchsorted(imu[:, 0], data.takeoff_t_s)) if data.takeoff_t_s is not None else 0
    yaw = data.calibrated_yaw_rad if data.calibrated_yaw_rad is not None else data.start_yaw_rad
    if rest >= 10:
        filt = ComplementaryFilter(params.attitude, quat_from_accel(imu[:rest, 1:4].mean(axis=0), yaw))
        filt.gyro_bias_radps = [float(b) for b in imu[:rest, 4:7].mean(axis=0)]
        first = rest
    else:
        filt = ComplementaryFilter(params.attitude, quat_from_accel(imu[0, 1:4], data.start_yaw_rad))
        first = 1
    out = np.empty((len(imu), 3, 3))
    out[:first] = filt.matrix()
    rows = imu.tolist()
    for k in range(first, len(rows)):
        filt.step(rows[k][0] - rows[k - 1][0], rows[k][1:4], rows[k][4:7])
        out[k] = filt.matrix()
    return out


@dataclass(frozen=True)
class Lanes:
    """Parameter sets integrated side by side; `rotor_plane` (bool per lane) picks the
    rotor-plane drag, else the paper's flat-body one (its alpha 0 is inertial, 1 flat-body)."""

    alpha: np.ndarray
    drag_x_per_s: np.ndarray
    drag_y_per_s: np.ndarray
    rotor_plane: np.ndarray

    @classmethod
    def of(cls, model: OdometryModel, drag_x: float, drag_y: float, alpha: float) -> Lanes:
        a = {OdometryModel.INERTIAL: 0.0, OdometryModel.FLAT_BODY: 1.0}.get(model, alpha)
        return cls(np.array([a]), np.array([drag_x]), np.array([drag_y]), np.array([model is OdometryModel.ROTOR_PLANE]))

    @classmethod
    def grid(cls, model: OdometryModel, drag_x: np.ndarray, drag_y: np.ndarray, alpha: float) -> Lanes:
        """One lane per (drag_x[k], drag_y[k]) of one model."""
        one = cls.of(model, 0.0, 0.0, alpha)
        return cls(np.full(drag_x.size, one.alpha[0]), np.asarray(drag_x, dtype=float), np.asarray(drag_y, dtype=float), np.full(drag_x.size, one.rotor_plane[0]))

    @classmethod
    def concat(cls, lanes: list[Lanes]) -> Lanes:
        return cls(*(np.concatenate([getattr(x, f) for x in lanes]) for f in ("alpha", "drag_x_per_s", "drag_y_per_s", "rotor_plane")))


def integrate(data: FlightData, rot: np.ndarray, lanes: Lanes, t0_s: float, p0: np.ndarray, v0: np.ndarray, at_t_s: np.ndarray) -> np.ndarray:
    """Horizontal positions (len(at_t_s), K, 2) of every lane, integrated from (p0, v0) at
    t0_s with the formula of racer.estimation.odometry.acceleration_ned."""
    imu = data.imu
    t = imu[:, 0]
    at = np.asarray(at_t_s, dtype=float)
    order = np.argsort(at)
    out = np.full((len(at), len(lanes.alpha), 2), np.nan)
    k0 = int(np.searchsorted(t, t0_s))
    px = np.full(len(lanes.alpha), float(p0[0]))
    py = np.full(len(lanes.alpha), float(p0[1]))
    vx = np.full(len(lanes.alpha), float(v0[0]))
    vy = np.full(len(lanes.alpha), float(v0[1]))
    a, dxs, dys, rotor = lanes.alpha, lanes.drag_x_per_s, lanes.drag_y_per_s, lanes.rotor_plane
    any_rotor, any_flat = bool(rotor.any()), bool((~rotor).any())  # each formula only where a lane needs it
    # per-sample quantities shared by all lanes
    r = rot
    f = imu[:, 1:4]
    thrust = r[:, :2, 2] * f[:, 2:3]  # (N, 2)
    meas = np.einsum("nij,nj->ni", r[:, :2, :2], f[:, :2])
    yaw = np.arctan2(r[:, 1, 0], r[:, 0, 0])
    c, s = np.cos(yaw), np.sin(yaw)
    # the rotor-plane model's vertical velocity: the truth's where the log has it
    vz = np.interp(t, data.truth_t_s, data.truth_vel_ned_mps[:, 2]) if data.has_truth and any_rotor else np.zeros(len(t))
    j = 0
    while j < len(order) and at[order[j]] < t0_s:
        j += 1
    for k in range(max(k0, 1), len(t)):
        while j < len(order) and at[order[j]] <= t[k - 1]:
            out[order[j], :, 0], out[order[j], :, 1] = px, py
            j += 1
        if j >= len(order):
            break
        dt = t[k] - t[k - 1]
        if any_flat:
            ck, sk = c[k], s[k]
            afx = -dxs * (ck * vx + sk * vy)
            afy = -dys * (-sk * vx + ck * vy)
            ax = thrust[k, 0] + a * (ck * afx - sk * afy) + (1 - a) * meas[k, 0]
            ay = thrust[k, 1] + a * (sk * afx + ck * afy) + (1 - a) * meas[k, 1]
        if any_rotor:
            rk = r[k]
            bx = a * -dxs * (rk[0, 0] * vx + rk[1, 0] * vy + rk[2, 0] * vz[k]) + (1 - a) * f[k, 0]
            by = a * -dys * (rk[0, 1] * vx + rk[1, 1] * vy + rk[2, 1] * vz[k]) + (1 - a) * f[k, 1]
            rx, ry = rk[0, 0] * bx + rk[0, 1] * by + thrust[k, 0], rk[1, 0] * bx + rk[1, 1] * by + thrust[k, 1]
            ax, ay = (np.where(rotor, rx, ax), np.where(rotor, ry, ay)) if any_flat else (rx, ry)
        vx = vx + ax * dt
        vy = vy + ay * dt
        px = px + vx * dt
        py = py + vy * dt
    while j < len(order):
        out[order[j], :, 0], out[order[j], :, 1] = px, py
        j += 1
    return out


# ---- drag identification ----------------------------------------------------------------

@dataclass(frozen=True)
class DragFit:
    drag_x_per_s: float
    drag_y_per_s: float
    objective: str  # gates | truth
    rms_error_m: float
    samples: int
    model: str = OdometryModel.ALPHA.value  # the odometry model the drag is of

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def _gate_errors(data: FlightData, rot: np.ndarray, lanes: Lanes, track: Track) -> np.ndarray:
    """(n_passages, K) horizontal distance of the podium-integrated path to each passed gate's
    centre at its passage time."""
    times = np.array([t for _, t in data.passages])
    pos = integrate(data, rot, lanes, data.imu[0, 0], data.start_ned_m, np.zeros(3), times)
    centres = np.array([track.gates[i].center_ned_m[:2] for i, _ in data.passages])
    return np.linalg.norm(pos - centres[:, None, :], axis=2)


def prediction_windows(data: FlightData, rot: np.ndarray, lanes: Lanes, window_s: float = PREDICTION_WINDOW_S):  # noqa: ANN201 - a generator
    """For each gate passage with `window_s` of log before it: the horizontal error (K, 2) of
    every lane after predicting from the true state at the window's start, and the true
    horizontal velocity at the gate."""
    for _, tg in data.passages:
        t0 = tg - window_s
        if t0 < data.imu[0, 0]:
            continue
        p0, v0 = data.truth_at(t0)
        pt, vt = data.truth_at(tg)
        pos = integrate(data, rot, lanes, t0, p0, v0, np.array([tg]))[0]
        yield pos - pt[:2], vt[:2]


def _window_errors(data: FlightData, rot: np.ndarray, lanes: Lanes) -> np.ndarray:
    """(n_windows, K) error after 1.8 s of prediction, ending at each gate passage."""
    rows = [np.linalg.norm(err, axis=1) for err, _ in prediction_windows(data, rot, lanes)]
    return np.asarray(rows).reshape(-1, len(lanes.alpha))


def fit_drag(flights: list[FlightData], params: EstimatorParams, tracks: dict[str, Track], objective: str = "gates",
             grid_max_per_s: float = 1.5, model: OdometryModel | None = None) -> DragFit:
    """d_x, d_y of `model` (default: the one the estimator flies on; the paper's flat-body drag
    for alpha and flat_body) that best match the gates (or the truth) over all flights: a coarse
    grid, then a fine one around its best."""
    model = params.odometry.model if model is None else OdometryModel(model)
    if objective not in ("gates", "truth"):
        raise ValueError(objective)
    if model is OdometryModel.INERTIAL:
        raise ValueError("the inertial odometry has no drag to fit")
    for f in flights:  # what the fit needs, said once per log rather than as a numpy error mid-fit
        if objective == "gates":
            track = tracks.get(f.track_name) if f.track_name is not None else None
            if track is None:
                raise LogError(f"{f.source}: the log names no known track (use --track)")
            if not f.passages:
                raise LogError(f"{f.source}: the flight passed no gate; --objective gates needs passages (try --objective truth)")
            bad = [i for i, _ in f.passages if not 0 <= i < len(track.gates)]
            if bad:
                raise LogError(f"{f.source}: passes gate {bad[0]}, but track {track.name} has {len(track.gates)} gates: the log is of another track")
        elif not f.has_truth:
            raise LogError(f"{f.source}: no /truth/state in this log; use --objective gates")
        elif not any(t - PREDICTION_WINDOW_S >= f.imu[0, 0] for _, t in f.passages):
            raise LogError(f"{f.source}: no gate passage with {PREDICTION_WINDOW_S} s of log before it, which --objective truth needs")
    rots = [attitude_track(f, params) for f in flights]

    def cost(dx: np.ndarray, dy: np.ndarray) -> tuple[np.ndarray, int]:
        lanes = Lanes.grid(model, dx, dy, params.odometry.alpha)
        errs = []
        for f, r in zip(flights, rots):
            if objective == "gates":
                errs.append(_gate_errors(f, r, lanes, tracks[f.track_name]))
            else:
                errs.append(_window_errors(f, r, lanes))
        e = np.vstack(errs)
        return np.sqrt(np.nanmean(e ** 2, axis=0)), e.shape[0]

    def grid(xs: np.ndarray, ys: np.ndarray) -> tuple[float, float, float, int]:
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        c, n = cost(gx.ravel(), gy.ravel())
        if not np.isfinite(c).any():
            raise LogError(f"{', '.join(f.source for f in flights)[:200]}: no drag coefficients give a finite error (the logs hold too few usable samples)")
        k = int(np.nanargmin(c))
        return float(gx.ravel()[k]), float(gy.ravel()[k]), float(c[k]), n

    coarse = np.linspace(0.0, grid_max_per_s, 31)
    bx, by, _, _ = grid(coarse, coarse)
    step = coarse[1] - coarse[0]
    fine_x = np.clip(np.linspace(bx - step, bx + step, 11), 0.0, None)
    fine_y = np.clip(np.linspace(by - step, by + step, 11), 0.0, None)
    bx, by, best, n = grid(fine_x, fine_y)
    if not flights or n == 0:
        raise LogError("no gate passages to fit the drag to")
    return DragFit(bx, by, objective, best, n, model.value)


# ---- the odometry comparison (paper Fig. 3) ---------------------------------------------

MODELS = (OdometryModel.INERTIAL, OdometryModel.FLAT_BODY, OdometryModel.ALPHA, OdometryModel.ROTOR_PLANE)


def compare_odometry(flights: list[FlightData], params: EstimatorParams) -> dict:
    """Per model, each with its drag (`Odometry.drag_of`): errors after 1.8 s of prediction
    before each gate (with the alpha model's longitudinal and lateral parts), and the
    accumulated error from the podium to each gate."""
    o = params.odometry
    lanes = Lanes.concat([Lanes.of(m, *o.drag_of(m), o.alpha) for m in MODELS])
    alpha_lane = MODELS.index(OdometryModel.ALPHA)
    window = {m.value: [] for m in MODELS}
    lon, lat = [], []
    accumulated = {m.value: [] for m in MODELS}
    for f in flights:
        if not f.has_truth:
            raise LogError(f"{f.source}: no /truth/state in this log; the comparison needs ground truth")
        rot = attitude_track(f, params)
        for err, vt in prediction_windows(f, rot, lanes):
            for m, e in zip(MODELS, err):
                window[m.value].append(float(np.linalg.norm(e)))
            u = vt / max(np.linalg.norm(vt), 1e-6)
            lon.append(float(abs(err[alpha_lane] @ u)))
            lat.append(float(abs(err[alpha_lane, 0] * -u[1] + err[alpha_lane, 1] * u[0])))
        times = np.array([t for _, t in f.passages])
        if len(times):
            pos = integrate(f, rot, lanes, f.imu[0, 0], f.truth_pos_ned_m[0], f.truth_vel_ned_mps[0], times)
            for n, (gi, tg) in enumerate(f.passages):
                pt, _ = f.truth_at(tg)
                for k, m in enumerate(MODELS):
                    accumulated[m.value].append({"gate": n, "error_m": float(np.linalg.norm(pos[n, k] - pt[:2]))})

    def stats(xs: list[float]) -> dict:
        a = np.asarray(xs, dtype=float)
        if a.size == 0:
            return {"mean_m": None, "median_m": None, "max_m": None, "n": 0}
        return {"mean_m": float(a.mean()), "median_m": float(np.median(a)), "max_m": float(a.max()), "n": int(a.size)}

    per_gate = {}
    for m in MODELS:
        by_gate: dict[int, list[float]] = {}
        for rec in accumulated[m.value]:
            by_gate.setdefault(rec["gate"], []).append(rec["error_m"])
        per_gate[m.value] = {str(g): float(np.mean(v)) for g, v in sorted(by_gate.items())}
    return {
        "flights": len(flights),
        "window_s": PREDICTION_WINDOW_S,
        "drag_x_per_s": o.drag_x_per_s,
        "drag_y_per_s": o.drag_y_per_s,
        "rotor_drag_x_per_s": o.rotor_drag_x_per_s,
        "rotor_drag_y_per_s": o.rotor_drag_y_per_s,
        "alpha": o.alpha,
        "estimator_model": o.model.value,
        "window_error": {m.value: stats(window[m.value]) for m in MODELS},
        "alpha_longitudinal": stats(lon),
        "alpha_lateral": stats(lat),
        "accumulated_error": {m.value: stats([r["error_m"] for r in accumulated[m.value]]) for m in MODELS},
        "accumulated_by_gate_m": per_gate,
    }


def plot_odometry(report: dict, path: Path) -> None:
    """A PNG (drawn with OpenCV): left, mean error after 1.8 s per model; right, mean
    accumulated error from the podium to each gate."""
    import cv2

    w, h = 1000, 420
    img = np.full((h, w, 3), 255, np.uint8)
    colours = {"inertial": (60, 60, 200), "flat_body": (60, 160, 60), "alpha": (200, 100, 30), "rotor_plane": (150, 40, 150)}
    font = cv2.FONT_HERSHEY_SIMPLEX
    # left: bars
    x0, y0, bw, gap = 50, 360, 90, 15
    vals = {m: report["window_error"][m]["mean_m"] or 0.0 for m in colours}
    top = max(max(vals.values()), 1e-3) * 1.15
    cv2.putText(img, f"error after {report['window_s']} s (m, mean)", (x0 - 20, 30), font, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.line(img, (x0 - 10, y0), (x0 + len(vals) * (bw + gap), y0), (0, 0, 0), 1)
    for i, (m, v) in enumerate(vals.items()):
        xa = x0 + i * (bw + gap)
        ya = int(y0 - (y0 - 60) * v / top)
        cv2.rectangle(img, (xa, ya), (xa + bw, y0), colours[m], -1)
        cv2.putText(img, f"{v:.2f}", (xa + 15, ya - 8), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(img, m, (xa + 2, y0 + 22), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    # right: lines over gates
    px0, px1, py0, py1 = 520, 970, 360, 60
    cv2.putText(img, "accumulated error from the podium (m)", (px0 - 10, 30), font, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    series = {m: [v for _, v in sorted(report["accumulated_by_gate_m"][m].items(), key=lambda kv: int(kv[0]))] for m in colours}
    n = max((len(v) for v in series.values()), default=0)
    top = max([max(v) for v in series.values() if v] + [1e-3]) * 1.1
    cv2.line(img, (px0, py0), (px1, py0), (0, 0, 0), 1)
    cv2.line(img, (px0, py0), (px0, py1), (0, 0, 0), 1)
    cv2.putText(img, f"{top:.1f}", (px0 - 45, py1 + 5), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    for m, v in series.items():
        pts = [(int(px0 + (px1 - px0) * (i + 0.5) / max(n, 1)), int(py0 - (py0 - py1) * val / top)) for i, val in enumerate(v)]
        for a, b in zip(pts, pts[1:]):
            cv2.line(img, a, b, colours[m], 2, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, p, 4, colours[m], -1)
    for i in range(n):
        cv2.putText(img, str(i + 1), (int(px0 + (px1 - px0) * (i + 0.5) / n) - 5, py0 + 20), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, "gate", (px1 - 40, py0 + 45), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    if not cv2.imwrite(str(path), img):
        raise LogError(f"{path}: cannot write the plot")


