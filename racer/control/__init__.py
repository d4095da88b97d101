"""The paper's path planning and control ("Path planning", "Control"): gate centre-line
planner, risk-aware speed, velocity, attitude and thrust loops producing rate commands."""
