"""A Gymnasium environment around racer's simulator: `gymnasium.make("racer/Race-v0")`.

The agent is the flight program's controller: every 20 ms (50 Hz, as the paper's) it sends the
rate controller body rates and collective throttle, and sees the true state (optionally the
camera frame too). It is judged by the referee of `racer fly`: a run ends when the drone
finishes, crashes, misses a gate or leaves the hall (termination), or at the track's time limit
(truncation).

- observation: 19 float32: position NED (m), velocity NED (m/s), attitude quaternion w, x,
  y, z (FRD body to NED), body rates (rad/s), the next gate's centre relative to the drone
  (NED, m) and its flight direction (unit, NED); after the last gate, the last gate's. With
  `camera=True` a dict of that ("state") and the active camera's frame ("image", RGB, shrunk
  to `image_size`).
- action: four numbers in [-1, 1] (gymnasium's advice for Box actions): roll, pitch and yaw
  rate as fractions of the rate controller's full rate (404 deg/s, FRD) and throttle, -1 idle
  to +1 full; the drone is armed throughout. `command(action)` gives the RateCommand.
- reward: progress, the metres of distance to the next gate's centre made good each step, 10
  for each gate passed, and -10 for a crash (a run that ends other than finished or out of time).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from racer.camera import load_camera_set
from racer.messages import RateCommand
from racer.sim.referee import RunEnd
from racer.sim.vehicle import load_vehicle
from racer.sim.world import SimWorld
from racer.track import load_track

DT_S = 0.02  # the paper's 50 Hz command rate
GATE_REWARD = 10.0
CRASH_REWARD = -10.0
OBS_SIZE = 19
# the observation's bounds: a hall's coordinates (racer.track), speeds, a quaternion, the
# gyro's range, offsets across a hall, a unit vector
OBS_BOUND = np.array([1000.0] * 3 + [100.0] * 3 + [1.0] * 4 + [35.0] * 3 + [2000.0] * 3 + [1.0] * 3, np.float32)


class RaceEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1 / DT_S))}

    def __init__(self, track: str = "austin", vehicle: str = "racer_ai", camera: bool = False, image_size: tuple[int, int] = (120, 200),
                 environment: str | None = None, render_mode: str | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.track = load_track(track)
        self.vehicle = load_vehicle(vehicle)
        self.cameras = load_camera_set()
        self.camera = camera or render_mode == "rgb_array"
        self.with_image = camera
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.render_mode = render_mode
        self._env_name = environment
        self.max_rate_radps = np.radians(np.asarray(self.vehicle.values["rate_controller"]["max_rate_degps"], dtype=float))
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        state = spaces.Box(-OBS_BOUND, OBS_BOUND, (OBS_SIZE,), np.float32)
        self.observation_space = (spaces.Dict({"state": state, "image": spaces.Box(0, 255, (*self.image_size, 3), np.uint8)})
                                  if camera else state)
        self.world: SimWorld | None = None
        self._feed = None

    # ---- gymnasium --------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        if self.world is not None:
            self.world.close()
        run_seed = int(self.np_random.integers(0, 2**31 - 1))
        self.world = SimWorld(self.track, self.vehicle, self.cameras, None, run_seed, takeoff_t_s=0.0)
        self._t, self._tick = 0.0, 0
        self._passed = 0
        self._dist = math.inf
        self._dist = self._gate_distance()
        if self.camera:
            from racer.control.planner import choose_camera_sign
            from racer.control.tuning import load_tuning
            from racer.sim.camera_feed import SimulatedCamera
            from racer.sim.scenery import environment, track_hall

            # the camera the flight program would fly this track with (right unless only left turns)
            side = "right" if choose_camera_sign(self.track, load_tuning("s5").heading.camera) > 0 else "left"
            self._feed = SimulatedCamera(self.cameras, side, self.track, environment(self._env_name or track_hall(self.track.name)), run_seed)
        return self._observation(), self._info()

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict]:
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        self.world.autopilot.send(self.command(action))
        self._tick += 1
        self._t = self._tick * DT_S
        self.world.advance_to(self._t)
        target = self._next_gate()  # before this step's passages: the gate this step flew towards
        passed = len(self.world.referee.passages)
        reward = GATE_REWARD * (passed - self._passed)
        # progress against the gate aimed at during the step; then the next one is the target
        reward += self._dist - self._distance_to(target)
        self._passed = passed
        self._dist = self._gate_distance()
        end, _ = self.world.end()
        truncated = end is RunEnd.TIMEOUT
        terminated = end is not None and not truncated
        if terminated and end is not RunEnd.FINISHED:
            reward += CRASH_REWARD
        return self._observation(), float(reward), terminated, truncated, self._info()

    def command(self, action: np.ndarray) -> RateCommand:
        """The rate command an action stands for (clipped to [-1, 1])."""
        a = np.clip(np.asarray(action, dtype=float).reshape(4), -1.0, 1.0)
        rates = a[:3] * self.max_rate_radps
        return RateCommand(self._t, float(rates[0]), float(rates[1]), float(rates[2]), float((a[3] + 1.0) / 2.0), True)

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array" or self.world is None or self._feed is None:
            return None
        return self._feed.image_at(self.world.truth())

    def close(self) -> None:
        if self.world is not None:
            self.world.close()
            self.world = None

    # ---- what the agent sees ------------------------------------------------------------------
    def _next_gate(self):  # noqa: ANN202 - a Gate
        """The gate to fly to: the first not yet passed (as of the last step; the last gate after the finish)."""
        k = min(self._passed, len(self.track.gates) - 1)
        return self.track.gates[k]

    def _distance_to(self, gate) -> float:  # noqa: ANN001 - a Gate
        s = self.world.truth()  # type: ignore[union-attr]
        d = float(np.linalg.norm(gate.center_ned_m - s.position_ned_m))
        return d if math.isfinite(d) else self._dist

    def _gate_distance(self) -> float:
        return self._distance_to(self._next_gate())

    def _observation(self) -> Any:
        s = self.world.truth()  # type: ignore[union-attr]
        g = self._next_gate()
        vec = np.concatenate([s.position_ned_m, s.velocity_ned_mps, s.attitude_world_from_body, s.rate_body_radps,
                              g.center_ned_m - s.position_ned_m, g.normal_ned]).astype(np.float32)
        vec = np.clip(np.nan_to_num(vec, nan=0.0), -OBS_BOUND, OBS_BOUND)
        if not self.with_image:
            return vec
        import cv2

        image = cv2.resize(self._feed.image_at(s), (self.image_size[1], self.image_size[0]), interpolation=cv2.INTER_AREA)  # type: ignore[union-attr]
        return {"state": vec, "image": image}

    def _info(self) -> dict:
        end, detail = self.world.end()  # type: ignore[union-attr]
        return {"t_s": self._t, "gates_passed": self._passed, "gates_total": len(self.track.gates),
                "end": None if end is None else end.value, "end_detail": detail}


gym.register(id="racer/Race-v0", entry_point="racer.gym:RaceEnv")
