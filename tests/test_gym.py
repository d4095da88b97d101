"""The Gymnasium environment: gymnasium's own checker, seeded runs, and the paper's controller
flown through it as a policy."""

import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import racer.gym  # noqa: E402,F401 - registers racer/Race-v0
from racer.control.tuning import load_tuning  # noqa: E402
from racer.estimation.params import EstimatorParams  # noqa: E402
from racer.flight.onboard import OnboardProgram  # noqa: E402


@pytest.mark.parametrize("camera", [False, True])
def test_gymnasium_s_checker_passes_without_a_warning(camera):
    from gymnasium.utils.env_checker import check_env

    env = gym.make("racer/Race-v0", track="demo", camera=camera)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    assert [str(w.message) for w in caught] == []
    obs, _ = env.reset(seed=0)
    if camera:
        assert obs["image"].shape == (120, 200, 3) and obs["image"].mean() > 5
    env.close()


def test_a_seed_gives_the_same_run_and_a_crash_ends_it():
    def run(seed):
        env = gym.make("racer/Race-v0", track="demo")
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(60):
            obs, r, term, trunc, info = env.step(np.array([0.0, -0.05, 0.0, 0.5], np.float32))
            out.append(obs)
        env.close()
        return np.array(out)

    assert np.array_equal(run(3), run(3))
    env = gym.make("racer/Race-v0", track="demo")
    env.reset(seed=1)
    total, k = 0.0, 0
    for k in range(1000):  # full throttle and a hard roll: into the floor or out of the hall
        obs, r, term, trunc, info = env.step(np.array([1.0, 0.0, 0.0, 1.0], np.float32))
        total += r
        if term or trunc:
            break
    assert term and not trunc and info["end"] not in (None, "finished") and total < -5
    env.close()


def test_the_paper_s_controller_as_a_policy_finishes_and_earns_the_gates():
    env = gym.make("racer/Race-v0", track="demo").unwrapped
    env.reset(seed=0)
    program = OnboardProgram(env.track, load_tuning("s5"), EstimatorParams.load(), None, None, 0, truth_state=lambda: env.world.truth())
    total, info, at_gates = 0.0, {}, []
    for _ in range(3000):
        cmd = program.control_step(env._t)
        action = np.array([cmd.roll_rate_radps, cmd.pitch_rate_radps, cmd.yaw_rate_radps] / env.max_rate_radps).tolist() + [2 * cmd.throttle_frac - 1]
        assert env.command(np.array(action)).throttle_frac == pytest.approx(cmd.throttle_frac)
        before = info.get("gates_passed", 0)
        obs, r, term, trunc, info = env.step(np.array(action, np.float32))
        total += r
        if info["gates_passed"] > before:
            at_gates.append(r)
        if term or trunc:
            break
    assert info["end"] == "finished" and info["gates_passed"] == 3
    assert len(at_gates) == 3 and all(9.5 < r < 10.5 for r in at_gates)  # the gate's 10, and that step's few cm of progress
    # progress: the legs flown, podium to gate 1 and on, less a little (the drone starts above the podium)
    legs = sum(np.linalg.norm(b.center_ned_m - a.center_ned_m) for a, b in zip(env.track.gates, env.track.gates[1:]))
    assert total > 30 + 0.9 * legs
    env.close()
