"""A random policy in chungus_bullet/JackalNav-v0, optionally with CHUNGUS's learned map in the
observation, and the steps per second it runs at.

    .venv/bin/python examples/random_agent.py                       # the lot, 200 steps
    .venv/bin/python examples/random_agent.py --world forest --steps 500 --map chungus
    .venv/bin/python examples/random_agent.py --vector 2            # two copies in subprocesses
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import chungus_bullet  # noqa: F401  (registers chungus_bullet/JackalNav-v0)
from chungus_bullet.envs import TraversabilityMap


def make(world: str, map_method: str | None):
    env = gym.make("chungus_bullet/JackalNav-v0", world=world)
    return TraversabilityMap(env, method=map_method, annotator="oracle") if map_method else env


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="lot", help="preset or world .json (default: lot)")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--map", default=None, choices=("chungus", "big-chungus", "lidar"),
                    help="add this method's BEV map to the observation (TraversabilityMap)")
    ap.add_argument("--vector", type=int, default=0, metavar="N", help="N copies in a gymnasium AsyncVectorEnv")
    args = ap.parse_args()

    if args.vector:
        env = gym.vector.AsyncVectorEnv([lambda: make(args.world, args.map)] * args.vector, context="spawn")
    else:
        env = make(args.world, args.map)
    env.action_space.seed(args.seed)
    obs, info = env.reset(seed=args.seed)
    episodes, total, t0 = 0, 0.0, time.perf_counter()
    for _ in range(args.steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        total += float(np.sum(reward))
        done = np.logical_or(terminated, truncated)
        if np.any(done):
            episodes += int(np.sum(done))
            if not args.vector:
                obs, info = env.reset()
    dt = time.perf_counter() - t0
    n = args.steps * max(args.vector, 1)
    print(f"{n} env steps in {dt:.1f} s: {n / dt:.1f} steps/s ({args.steps / dt:.1f} per copy); "
          f"{episodes} episode(s) ended, reward {total:.1f}")
    env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
