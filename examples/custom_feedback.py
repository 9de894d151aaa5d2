"""Wrap MountainCarContinuous-v0 with a FeedbackSpace and a FeedbackSource of our own.

The car is too weak to drive straight up the hill; it must swing back and forth. Our
teacher knows one rule: "whichever way you roll, roll faster". It gives feedback on the
car's velocity, never on the throttle, and TIPS finds the throttle that realises it.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from tips_gym import FeedbackSpace, TIPSWrapper


@dataclass
class Args:
    episodes: int = 5
    exploration_steps: int = 2000
    max_steps: int = 999
    seed: int = 0


# g(s): the car's velocity, for a batch of observations (position, velocity).
velocity = FeedbackSpace(["velocity"], lambda obs: obs[:, 1:2])


class RollFaster:
    """A FeedbackSource: ask for more speed in the direction of motion, half of the time."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, obs, info) -> None:
        pass

    def __call__(self, obs, action, info) -> np.ndarray:
        if self.rng.random() < 0.5:
            return np.zeros(1, dtype=np.int8)  # the teacher is silent
        direction = 1 if obs[1] >= 0 else -1
        return np.array([direction], dtype=np.int8)

    def close(self) -> None:
        pass


def main(args: Args) -> list[float]:
    env = gym.make("MountainCarContinuous-v0", max_episode_steps=args.max_steps)
    env = TIPSWrapper(
        env,
        feedback=RollFaster(args.seed),
        space=velocity,
        error_constant=0.0015,
        n_action_samples=100,
        n_exploration_steps=args.exploration_steps,
        seed=args.seed,
    )
    returns = []
    for episode in range(args.episodes):
        obs, _ = env.reset(seed=args.seed + episode)
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(env.predict(obs)[0])
            done = terminated or truncated
        stats = env.last_episode
        returns.append(stats["return"])
        print(
            f"episode {episode + 1}: return {stats['return']:7.1f} in {stats['steps']} steps, "
            f"feedback on {stats['feedback_rate']:.0%} of steps"
        )
    env.close()
    return returns


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name, value in vars(Args()).items():
        parser.add_argument(f"--{name.replace('_', '-')}", type=type(value), default=value)
    main(Args(**vars(parser.parse_args())))
