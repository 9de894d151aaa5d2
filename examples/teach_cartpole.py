"""Teach CartPole-v1 with a simulated non-expert teacher, then run the policy alone."""

import gymnasium as gym

from tips_gym import presets


def main(episodes: int = 10, seed: int = 0) -> float:
    env = presets.make_wrapper("CartPole-v1", teacher="non_expert", seed=seed)
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)  # the first reset learns the FDM
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(env.predict(obs)[0])
            done = terminated or truncated
        print(
            f"episode {episode + 1}: {env.last_episode['return']:.0f}, "
            f"feedback on {env.last_episode['feedback_rate']:.0%} of steps"
        )
    test_env, total, done = gym.make("CartPole-v1"), 0.0, False
    obs, _ = test_env.reset(seed=1234)
    while not done:  # the policy alone: no teacher, no learning
        obs, reward, terminated, truncated, _ = test_env.step(env.predict(obs)[0])
        total, done = total + float(reward), terminated or truncated
    print(f"policy alone: return {total:.0f}")
    return total


if __name__ == "__main__":
    main()
