"""The paper's simulation studies as campaigns: each a list of settings, flown N runs each on
the same seeds (paired: a setting's run k meets the same noise and gusts as another's).

A setting is the overrides of one run against the base flight (`racer fly` with the defaults):
the tuning, the modelled vision latency, the believed map's perturbation, the believed
calibration's, or GateNet's mask eroded or dilated. `paper` is the paper's figure for it where
the paper gives one (Fig. 4C, Fig. 5F, Fig. S2 and their text).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Setting:
    name: str
    overrides: dict = field(default_factory=dict)
    paper: str = ""


@dataclass(frozen=True)
class Campaign:
    name: str
    description: str
    settings: tuple[Setting, ...]
    vision_only: bool = False  # its settings change nothing on ground truth (latency, calibration, masks)

    @property
    def generated(self) -> bool:
        """Each run flies a track generated from its seed, not the campaign's --track."""
        return any("generated" in s.overrides for s in self.settings)


CAMPAIGNS: dict[str, Campaign] = {c.name: c for c in (
    Campaign("controller", "the controller additions S.1-S.5 (paper Fig. 4C, austin)", (
        Setting("S.1", {"tuning": "s1"}, "5/10 (half the runs)"),
        Setting("S.2", {"tuning": "s2"}, "8/10"),
        Setting("S.3", {"tuning": "s3"}),
        Setting("S.4", {"tuning": "s4"}, "4.7 m/s mean"),
        Setting("S.5", {"tuning": "s5"}, "10/10, 5.4 m/s mean"),
    )),
    Campaign("map", "the believed map perturbed against the true one (paper Fig. 5F)", (
        Setting("exact map", {}),
        Setting("gates ±1 m", {"map": {"position_m": 1.0}}),
        Setting("gates ±3 m", {"map": {"position_m": 3.0}}, "finishes"),
        Setting("gates ±5 m", {"map": {"position_m": 5.0}}, "6/10 (12 m between gates)"),
        Setting("gate yaw ±20°", {"map": {"yaw_deg": 20.0}}),
        Setting("gate yaw ±40°", {"map": {"yaw_deg": 40.0}}),
        Setting("podium 1 m off", {"map": {"podium_m": 1.0}}),
    )),
    Campaign("calibration", "the believed camera calibration against the true one, and GateNet's mask eroded or dilated (paper Fig. S2)", (
        Setting("exact calibration", {}),
        Setting("focal 90 %", {"calibration": {"focal_scale": 0.90}}),
        Setting("focal 95 %", {"calibration": {"focal_scale": 0.95}}),
        Setting("focal 105 %", {"calibration": {"focal_scale": 1.05}}),
        Setting("focal 110 %", {"calibration": {"focal_scale": 1.10}}),
        Setting("camera yaw 5°", {"calibration": {"yaw_deg": 5.0}}),
        Setting("camera yaw 10°", {"calibration": {"yaw_deg": 10.0}}),
        Setting("mask eroded 2 px", {"mask_px": -2}),
        Setting("mask eroded 4 px", {"mask_px": -4}, "failed"),
        Setting("mask dilated 2 px", {"mask_px": 2}),
        Setting("mask dilated 4 px", {"mask_px": 4}),
    ), vision_only=True),
    Campaign("odometry", "the paper's three odometry models (inertial, flat-body, alpha) and ours (rotor-plane) on every run's log (paper Fig. 3A/B)", (
        Setting("flights", {"log": True}, "alpha the best (Fig. 3A/B)"),
    )),
    Campaign("tracks", "generated tracks of every kind, a new track each run (racer track generate; 8 gates)", tuple(
        Setting(kind, {"generated": {"kind": kind, "gates": 8}}) for kind in ("slalom", "hairpin", "s-curve", "climb", "random"))),
    Campaign("latency", "vision latency, frame arrival to the fix in the estimator, 0 to 100 ms", (
        Setting("0 ms", {"vision_latency_s": 0.0}),
        Setting("20 ms", {"vision_latency_s": 0.02}),
        Setting("50 ms", {"vision_latency_s": 0.05}),
        Setting("100 ms", {"vision_latency_s": 0.1}),
    ), vision_only=True),
)}
