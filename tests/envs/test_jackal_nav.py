"""chungus_bullet/JackalNav-v0 and the TraversabilityMap wrapper, on the small corridor world."""
import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import chungus_bullet  # noqa: F401  (registers the env)
from chungus_bullet.envs import JackalNavEnv, TraversabilityMap
from chungus_bullet.envs.jackal_nav import CRASH_PENALTY, REACH_BONUS
from chungus_bullet.run.config import RunConfig

from ..nav.worlds import corridor_world


@pytest.fixture(scope="module")
def corridor(tmp_path_factory):
    p = tmp_path_factory.mktemp("world") / "corridor.json"
    p.write_text(json.dumps(corridor_world()))
    return str(p)


# the raw env's actions are in the robot's units (m/s, rad/s); NormalizedActions gives [-1, 1]^2
@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")
def test_the_env_is_registered_and_passes_gymnasiums_checker(corridor):
    env = gym.make("chungus_bullet/JackalNav-v0", world=corridor, render_mode="rgb_array")
    try:
        check_env(env.unwrapped)
        obs, info = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        assert env.render().shape == obs["rgb"].shape and info["world"] == "test_corridor"
    finally:
        env.close()


def test_the_same_seed_gives_the_same_observations(corridor):
    env = JackalNavEnv(world=corridor)
    try:
        runs = []
        for _ in range(2):
            obs, _ = env.reset(seed=5)
            seq = [obs]
            for a in ([0.5, 0.0], [0.5, 0.3], [0.2, -0.4]):
                seq.append(env.step(np.array(a, np.float32))[0])
            runs.append(seq)
        for a, b in zip(*runs):
            assert all(np.array_equal(a[k], b[k]) for k in a)
    finally:
        env.close()


def test_driving_straight_into_the_block_is_a_crash_with_a_penalty(corridor):
    env = JackalNavEnv(world=corridor)
    try:
        obs, info = env.reset(seed=0)
        d0, total = info["distance"], 0.0
        for _ in range(200):
            obs, r, terminated, truncated, info = env.step(np.array([0.8, 0.0], np.float32))
            total += r
            if terminated or truncated:
                break
        assert terminated and not truncated and info["crashed"] and "parking_block" in info["crash_with"]
        progress = d0 - info["distance"]
        assert total == pytest.approx(progress - CRASH_PENALTY, abs=1e-6) and 2.5 < progress < 4.5
        assert obs["pose"][0] == pytest.approx(env.state.pose[0], abs=1e-5)
    finally:
        env.close()


def test_the_time_limit_truncates_and_a_reached_goal_terminates_with_the_bonus(corridor):
    env = JackalNavEnv(world=corridor, config=RunConfig().updated({"limits.timeout_s": 1.0}))
    try:
        env.reset(seed=0)
        steps = [env.step(np.zeros(2, np.float32)) for _ in range(11)]      # the limit is passed on step 11
        assert [s[3] for s in steps] == [False] * 10 + [True] and not any(s[2] for s in steps)
        assert steps[-1][4]["outcome"] == "timeout" and steps[-1][4]["reason"] == "timeout after 1 s"
        env.reset(seed=0, options={"task": "corridor"})
        env.state = env.sim.reset((9.5, 0.0, 0.0))                   # next to the goal (tolerance 0.8 m)
        env.dist = env._distance()
        obs, r, terminated, truncated, info = env.step(np.array([0.8, 0.0], np.float32))
        assert terminated and info["waypoint"] == 1 and r > REACH_BONUS
    finally:
        env.close()


def test_standing_still_is_stuck_and_braking_is_not_a_control_step(corridor):
    """The episode's stuck rule (envs/endings.py): every pose of the last stuck_time s within
    stuck_radius truncates; a brake steps the physics without advancing the tick or the sensors."""
    env = JackalNavEnv(world=corridor, sensors={"camera": 3},
                       config=RunConfig().updated({"limits.stuck_time": 2.0, "limits.timeout_s": 100.0}))
    try:
        env.reset(seed=0)
        for _ in range(5):
            env.step(np.array([0.8, 0.0], np.float32))
        _, info = env.brake()
        assert env.tick == 5 and 1 <= len(info["physics"]) <= 10 and abs(float(env.state.vel[0])) < 0.05
        assert env.sensors.camera is None
        _, _, _, _, info = env.step(np.zeros(2, np.float32))                # tick 6: the camera's
        assert env.sensors.camera is not None and env.sensors.tick == 6
        out = [env.step(np.zeros(2, np.float32)) for _ in range(30)]
        done = [i for i, o in enumerate(out) if o[3]]
        assert done and out[done[0]][4]["outcome"] == "stuck" and not any(o[2] for o in out[:done[0] + 1])
    finally:
        env.close()


def test_bad_reset_options_and_render_modes_are_refused(corridor):
    with pytest.raises(ValueError, match="render_mode"):
        JackalNavEnv(world=corridor, render_mode="human")
    env = JackalNavEnv(world=corridor)
    try:
        with pytest.raises(ValueError, match="unknown reset options"):
            env.reset(seed=0, options={"wrold": "lot"})
    finally:
        env.close()


def test_the_wrapper_adds_the_learned_map_and_asks_between_steps(corridor):
    env = TraversabilityMap(JackalNavEnv(world=corridor), method="chungus", annotator="oracle", size=64)
    try:
        obs, info = env.reset(seed=0)
        assert env.observation_space.contains(obs) and obs["map"].shape == (64, 64)
        assert info["asked"] is not None and info["asked"].n_labels >= 1      # the first image is always novel
        asks = 1
        for _ in range(12):
            obs, r, term, trunc, info = env.step(np.array([0.5, 0.0], np.float32))
            asks += info["asked"] is not None
        assert env.observation_space.contains(obs)
        assert asks >= 2 and len(env.learner.labels) >= 3
        seen = obs["map"] != 0.5
        assert seen.sum() > 100                                              # the camera's cells ahead
    finally:
        env.close()


def test_two_copies_run_in_an_async_vector_env(corridor):
    import functools
    envs = gym.vector.AsyncVectorEnv([functools.partial(JackalNavEnv, world=corridor)] * 2, context="spawn")
    try:
        obs, info = envs.reset(seed=[3, 3])
        assert obs["rgb"].shape == (2, 240, 424, 3) and np.array_equal(obs["rgb"][0], obs["rgb"][1])
        for _ in range(5):
            obs, r, term, trunc, info = envs.step(np.tile(np.array([0.5, 0.2], np.float32), (2, 1)))
        assert np.array_equal(obs["pose"][0], obs["pose"][1]) and r.shape == (2,)
    finally:
        envs.close()


def test_the_random_agent_example_runs_and_reports_its_speed(corridor):
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[2]
    p = subprocess.run([sys.executable, "examples/random_agent.py", "--world", corridor, "--steps", "20"],
                       capture_output=True, text=True, cwd=repo)
    assert p.returncode == 0, p.stderr
    assert "20 env steps in" in p.stdout and "steps/s" in p.stdout


@pytest.mark.slow
def test_a_generator_kind_makes_a_new_world_per_seed():
    env = JackalNavEnv(kind="lot")
    try:
        a, info_a = env.reset(seed=1)
        b, _ = env.reset(seed=1)
        assert np.array_equal(a["rgb"], b["rgb"]) and info_a["world"].startswith("lot")
        c, _ = env.reset(seed=2)
        assert not np.array_equal(a["rgb"], c["rgb"])                        # another seed: another lot
        env.reset(seed=0, options={"world": "lot", "kind": None})            # back to the preset
        assert env.world_spec.name == "lot"
    finally:
        env.close()


def test_normalized_actions_map_the_unit_box_onto_the_command_box(corridor):
    from chungus_bullet.envs import NormalizedActions

    env = NormalizedActions(JackalNavEnv(world=corridor, sensors={}))
    try:
        base = env.unwrapped
        assert env.action_space.low.tolist() == [-1.0, -1.0] and env.action_space.high.tolist() == [1.0, 1.0]
        assert env.action(np.array([1.0, -1.0])).tolist() == pytest.approx([base.action_space.high[0],
                                                                           base.action_space.low[1]])
        assert env.action(np.array([0.0, 0.0])).tolist() == pytest.approx([0.0, 0.0], abs=1e-6)
        assert env.action(np.array([5.0, 0.5])).tolist() == pytest.approx([base.action_space.high[0],
                                                                          0.5 * base.action_space.high[1]])
    finally:
        env.close()


@pytest.mark.slow
def test_stable_baselines3_checks_the_env_and_ppo_trains_on_it(corridor):
    """A real RL client: SB3's own env checker takes depth as an image ((H, W, 1); it remarks that
    a float image in metres is not normalised, so a CNN policy takes `normalize_images=False`) and
    the normalised action box; then PPO with its MultiInputPolicy trains 128 steps."""
    import warnings

    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_checker import check_env as sb3_check

    from chungus_bullet.envs import NormalizedActions

    env = NormalizedActions(JackalNavEnv(world=corridor, config=RunConfig().updated({"limits.timeout_s": 5.0})))
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            sb3_check(env, warn=True)
        said = [str(w.message) for w in caught]
        assert not [m for m in said if "neither an image nor a 1D vector" in m or "symmetric" in m], said
        assert [m for m in said if "depth is an image" in m]
        model = PPO("MultiInputPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu", verbose=0)
        model.learn(total_timesteps=128)
        assert model.num_timesteps >= 128
    finally:
        env.close()
