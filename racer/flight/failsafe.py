"""Failsafes: faults of the sensors, the camera, GateNet, the threads, the autopilot link and
the estimate, each detected within 0.2 s and answered with a defined action (racer.messages
FailsafeAction). The paper is silent on failsafes; every threshold here is ours, chosen
against the sensors' nominal rates and checked by tests/test_failsafe.py.

Pure: the onboard program feeds it observations with their flight-clock times and asks
`update(t_s)` at the control rate; it answers the events that began or ended and the action in
force (the strongest of the active faults'). No clocks, no threads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from racer.messages import FailsafeAction, FailsafeEvent, FailsafeKind, LinkStatus, StateSample

A = FailsafeAction
K = FailsafeKind


@dataclass(frozen=True)
class FailsafeParams:
    imu_silent_s: float = 0.08  # ours: 34 samples of the 430 Hz IMU missing (50 ms was seen from a starved simulator on 2 loaded cores)
    imu_stuck_samples: int = 25  # ours: this many consecutive bit-identical samples (58 ms); noise makes even a drone at rest differ
    imu_recover_s: float = 0.1  # ours: good samples for this long clear an IMU fault
    imu_descend_after_s: float = 1.0  # ours: an IMU fault longer than this lands the drone
    camera_lost_s: float = 0.15  # ours: 9 frames of the 60 Hz camera missing
    vision_outage_level_s: float = 2.0  # ours: without usable frames for this long, stop racing (odometry drifts ~0.5 m/s)
    vision_outage_descend_s: float = 5.0
    frozen_frames: int = 3  # ours: three identical frames are a frozen camera (a repeat is refused at once; the simulator's static podium repeats one pair in ~100)
    thread_stall_s: float = 0.12  # ours: a thread busy with one input this long has stopped answering (vision p99 in real time ~26 ms)
    link_lost_s: float = 0.1  # ours: five 50 Hz commands without an acknowledgement
    max_speed_mps: float = 30.0  # ours: well above the Racer AI's ~15 m/s top speed
    bounds_margin_m: float = 10.0  # ours: around the track's gates and podium
    max_height_m: float = 12.0


MAX_HISTORY = 10_000


@dataclass
class _Active:
    since_s: float
    t_fault_s: float
    action: FailsafeAction
    reason: str


def track_bounds(points_ned_m: np.ndarray, margin_m: float) -> tuple[np.ndarray, np.ndarray]:
    pts = np.asarray(points_ned_m, dtype=float)
    return pts[:, :2].min(axis=0) - margin_m, pts[:, :2].max(axis=0) + margin_m


@dataclass
class FailsafeMonitor:
    params: FailsafeParams
    bounds_lo_ned_m: np.ndarray
    bounds_hi_ned_m: np.ndarray
    watch_camera: bool = True
    watch_imu: bool = True  # False when the controller flies on ground truth (tests, studies)
    active: dict[FailsafeKind, _Active] = field(default_factory=dict)
    history: list[FailsafeEvent] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._t_imu_good_s = math.nan  # time of the last good IMU sample
        self._t_imu_seen_s = math.nan  # time of the last IMU sample of any kind
        self._imu_bad_until_s = -math.inf
        self._last_imu_row: np.ndarray | None = None
        self._same_rows = 0
        self._t_stuck_from_s = math.nan
        self._imu_problem: tuple[FailsafeKind, float, str] | None = None
        self._t_frame_s = math.nan
        self._frame_digest: bytes | None = None
        self._same_frames = 0
        self._t_frame_prev_s = math.nan
        self._t_repeat_from_s = math.nan
        self._t_vision_good_s = math.nan  # last frame that was neither frozen nor non-finite
        self._vision_problem: tuple[FailsafeKind, float, str] | None = None
        self._busy: dict[str, float] = {}
        self._external: dict[str, float] = {}
        self._t_imu_arrived_s: float | None = None
        self._link: LinkStatus | None = None
        self._state: StateSample | None = None
        self._t_start_s: float | None = None
        self._new: list[FailsafeEvent] = []

    # ---- observations --------------------------------------------------------------------
    def observe_imu(self, rows: np.ndarray) -> np.ndarray:
        """IMU rows as read; returns the mask of rows fit to use (finite, not a stuck repeat).
        Vectorised for the usual packet (all finite, no repeats); sample by sample otherwise."""
        if not len(rows):
            return np.zeros(0, bool)
        finite = np.isfinite(rows).all(axis=1)
        prev = rows[:-1, 1:]
        same = np.empty(len(rows), bool)
        same[0] = self._last_imu_row is not None and bool(np.array_equal(rows[0, 1:], self._last_imu_row))
        same[1:] = (rows[1:, 1:] == prev).all(axis=1)
        t_last = float(rows[-1, 0])
        if finite.all() and not same.any() and self._same_rows == 0:
            self._t_imu_seen_s = t_last
            self._last_imu_row = rows[-1, 1:].copy()
            if t_last >= self._imu_bad_until_s:
                self._t_imu_good_s = t_last
            return finite
        ok = finite.copy()
        for k in range(len(rows)):
            row = rows[k]
            t = float(row[0]) if math.isfinite(row[0]) else self._t_imu_seen_s
            self._t_imu_seen_s = t
            if not finite[k]:
                if self._imu_problem is None or self._imu_problem[0] is not K.IMU_NONFINITE or self._imu_problem[1] <= self._t_imu_good_s:
                    self._imu_problem = (K.IMU_NONFINITE, t, "non-finite IMU sample")
                self._imu_bad_until_s = t + self.params.imu_recover_s
                continue
            if self._last_imu_row is not None and np.array_equal(row[1:], self._last_imu_row):
                if self._same_rows == 0:
                    self._t_stuck_from_s = t
                self._same_rows += 1
                if self._same_rows >= self.params.imu_stuck_samples - 1:
                    if self._same_rows == self.params.imu_stuck_samples - 1:
                        self._imu_problem = (K.IMU_STUCK, self._t_stuck_from_s, f"{self.params.imu_stuck_samples} identical IMU samples")
                    self._imu_bad_until_s = t + self.params.imu_recover_s
                    ok[k] = False
                    continue
            else:
                self._same_rows = 0
            self._last_imu_row = row[1:].copy()
            if t >= self._imu_bad_until_s:
                self._t_imu_good_s = t
        return ok

    def observe_frame(self, t_exposure_s: float, digest: bytes) -> bool:
        """A frame reached the vision thread; False when it must not be used (frozen)."""
        self._t_frame_prev_s, self._t_frame_s = self._t_frame_s, t_exposure_s
        if digest == self._frame_digest:
            if self._same_frames == 0:
                self._t_repeat_from_s = self._t_frame_prev_s  # the frame that is being repeated
            self._same_frames += 1
        else:
            self._same_frames = 0
            self._frame_digest = digest
        if self._same_frames == 0:
            return True
        # a repeat gives no fix at once; the camera is declared frozen from the frozen_frames-th
        if self._same_frames + 1 >= self.params.frozen_frames:
            self._vision_problem = (K.CAMERA_FROZEN, self._t_repeat_from_s, f"{self._same_frames + 1} identical frames")
        return False

    def observe_gatenet(self, t_exposure_s: float, finite: bool) -> None:
        if finite:
            self._t_vision_good_s = t_exposure_s
            self._vision_problem = None
        else:
            self._vision_problem = (K.GATENET_NONFINITE, t_exposure_s, "GateNet output not finite")

    def imu_arrived(self, t_s: float) -> None:
        """Real time: the sensor reader got IMU samples at t_s (they may still be queued)."""
        self._t_imu_arrived_s = t_s

    def stalled_elsewhere(self, thread: str, since_s: float | None) -> None:
        """A stall seen outside the monitor (the main thread watching the control thread)."""
        if since_s is None:
            self._external.pop(thread, None)
        else:
            self._external[thread] = since_s

    def busy(self, thread: str, since_s: float | None) -> None:
        """A thread began (since_s) or finished (None) its current input."""
        if since_s is None:
            self._busy.pop(thread, None)
        else:
            self._busy[thread] = since_s

    def observe_link(self, status: LinkStatus) -> None:
        self._link = status

    def observe_state(self, state: StateSample) -> None:
        self._state = state

    # ---- judgement -----------------------------------------------------------------------
    def update(self, t_s: float) -> list[FailsafeEvent]:
        """Judge everything observed up to t_s; returns the events that began or cleared."""
        p = self.params
        if self._t_start_s is None:
            self._t_start_s = t_s
        self._new = []
        # IMU
        t_good = self._t_imu_good_s if math.isfinite(self._t_imu_good_s) else self._t_start_s
        imu_fault = None
        # samples the reader got that still wait for a busy estimator are not silence
        waiting = self._t_imu_arrived_s is not None and t_s - self._t_imu_arrived_s <= p.imu_silent_s
        if self.watch_imu:
            # bad samples since the last good one are a fault at once; silence after a while
            if self._imu_problem is not None and self._t_imu_seen_s >= self._imu_problem[1] and self._imu_bad_until_s > t_good:
                imu_fault = self._imu_problem
            elif t_s - t_good > p.imu_silent_s and not waiting:
                imu_fault = (K.IMU_SILENT, t_good, f"no IMU sample for {1e3 * (t_s - t_good):.0f} ms")
        for kind in (K.IMU_SILENT, K.IMU_STUCK, K.IMU_NONFINITE):
            if imu_fault is not None and imu_fault[0] is kind:
                long = t_s - imu_fault[1] > p.imu_descend_after_s
                self._set(kind, t_s, imu_fault[1], A.DESCEND if long else A.LEVEL_AND_SLOW, imu_fault[2])
            elif imu_fault is None or kind is not imu_fault[0]:
                self._clear(kind, t_s)
        # camera and GateNet: short outages fly on, on odometry; long ones stop the race
        busy = dict(self._busy)
        escalated = A.CONTINUE
        if self.watch_camera:
            t_frame = self._t_frame_s if math.isfinite(self._t_frame_s) else self._t_start_s
            # a vision thread busy with one frame reads no others: that is its stall, not the camera's
            lost = t_s - t_frame > p.camera_lost_s and "vision" not in busy
            t_vis = self._t_vision_good_s if math.isfinite(self._t_vision_good_s) else self._t_start_s
            outage = t_s - min(t_vis, t_frame)
            escalated = A.DESCEND if outage > p.vision_outage_descend_s else A.LEVEL_AND_SLOW if outage > p.vision_outage_level_s else A.CONTINUE
            if lost:
                self._set(K.CAMERA_LOST, t_s, t_frame, escalated, f"no frame for {1e3 * (t_s - t_frame):.0f} ms")
            else:
                self._clear(K.CAMERA_LOST, t_s)
            vp = self._vision_problem
            for kind in (K.CAMERA_FROZEN, K.GATENET_NONFINITE):
                if vp is not None and vp[0] is kind:
                    self._set(kind, t_s, vp[1], escalated, vp[2])
                else:
                    self._clear(kind, t_s)
        # threads (the estimator's stall is also why IMU samples stop reaching the estimate)
        stalled = {n: s for n, s in busy.items() if t_s - s > p.thread_stall_s}
        for name, since in self._external.items():
            stalled.setdefault(name, since)
        if stalled:
            name, since = min(stalled.items(), key=lambda kv: kv[1])
            action = escalated if name == "vision" else A.LEVEL_AND_SLOW
            self._set(K.THREAD_STALLED, t_s, since, action, f"{', '.join(sorted(stalled))} thread busy for {1e3 * (t_s - since):.0f} ms")
        else:
            self._clear(K.THREAD_STALLED, t_s)
        # autopilot link
        if self._link is not None:
            last = self._link.t_last_ack_s if math.isfinite(self._link.t_last_ack_s) else self._t_start_s
            if not self._link.connected or t_s - last > p.link_lost_s:
                self._set(K.LINK_LOST, t_s, last, A.LEVEL_AND_SLOW, f"no acknowledgement from the autopilot for {1e3 * (t_s - last):.0f} ms")
            else:
                self._clear(K.LINK_LOST, t_s)
        # the estimate
        st = self._state
        if st is not None:
            if not st.is_finite():
                self._set(K.ESTIMATE_DIVERGED, t_s, st.t_s, A.DESCEND, "estimate not finite")
            elif float(np.linalg.norm(st.velocity_ned_mps)) > p.max_speed_mps:
                self._set(K.ESTIMATE_DIVERGED, t_s, st.t_s, A.DESCEND, f"estimated speed {np.linalg.norm(st.velocity_ned_mps):.0f} m/s")
            else:
                self._clear(K.ESTIMATE_DIVERGED, t_s)
            xy = st.position_ned_m[:2]
            out = st.is_finite() and (np.any(xy < self.bounds_lo_ned_m) or np.any(xy > self.bounds_hi_ned_m) or st.height_m > p.max_height_m)
            if out:
                self._set(K.OUT_OF_BOUNDS, t_s, st.t_s, A.DESCEND, f"estimate at {xy[0]:.1f}, {xy[1]:.1f}, {st.height_m:.1f} m up, outside the track's bounds")
            else:
                self._clear(K.OUT_OF_BOUNDS, t_s)
        return self._new

    @property
    def action(self) -> FailsafeAction:
        if not self.active:
            return A.CONTINUE
        return max((a.action for a in self.active.values()), key=lambda a: a.severity)

    @property
    def imu_faulted(self) -> bool:
        return any(k in self.active for k in (K.IMU_SILENT, K.IMU_STUCK, K.IMU_NONFINITE))

    def _set(self, kind: FailsafeKind, t_s: float, t_fault_s: float, action: FailsafeAction, reason: str) -> None:
        cur = self.active.get(kind)
        if cur is not None and cur.action.severity >= action.severity:
            return
        self.active[kind] = _Active(t_s if cur is None else cur.since_s, t_fault_s if cur is None else cur.t_fault_s, action, reason)
        ev = FailsafeEvent(t_s, kind, action, reason, t_fault_s if cur is None else cur.t_fault_s)
        self._new.append(ev)
        self._remember(ev)

    def _clear(self, kind: FailsafeKind, t_s: float) -> None:
        cur = self.active.pop(kind, None)
        if cur is not None:
            ev = FailsafeEvent(t_s, kind, cur.action, f"cleared after {t_s - cur.since_s:.2f} s", cur.t_fault_s, cleared=True)
            self._new.append(ev)
            self._remember(ev)

    def _remember(self, ev: FailsafeEvent) -> None:
        if len(self.history) < MAX_HISTORY:  # a flapping fault could otherwise grow it without bound (the log has every event)
            self.history.append(ev)
