"""``action_policy()``: the policy on its own gives the actions ``predict`` gives."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from tips_gym.feedback import NoFeedback
from tips_gym.methods.dcoach import DCOACHWrapper
from tips_gym.methods.teleoperation import ActionTeleopWrapper

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")  # torch.jit in torch 2.9+


def test_dcoach_action_policy_scripted_matches_predict() -> None:
    wrapper = DCOACHWrapper(
        gym.make("Pendulum-v1"), NoFeedback(1), error_constant=0.5, n_normalisation_steps=50,
        seed=0,
    )  # fmt: skip
    wrapper.learn_model()  # fits the input statistics the module must carry
    module = torch.jit.script(wrapper.action_policy())
    obs = np.random.default_rng(1).uniform(-8, 8, size=(32, 3)).astype(np.float32)
    want = np.stack([wrapper.predict(o)[0] for o in obs])
    got = module(torch.as_tensor(obs)).numpy()
    # one batch of 32 against 32 single rows: float32 sums in another order, a few ulp
    np.testing.assert_allclose(got, want, atol=1e-6, rtol=1e-5)
    assert got.shape == (32, 1) and np.abs(got).max() <= 2.0
    with torch.no_grad():
        wrapper.policy.net[0].bias.add_(1.0)  # teaching on does not change the exported copy
    np.testing.assert_array_equal(module(torch.as_tensor(obs)).numpy(), got)
    wrapper.close()


def test_a_method_without_a_policy_has_nothing_to_export() -> None:
    wrapper = ActionTeleopWrapper(gym.make("CartPole-v1"), lambda obs: 1)
    with pytest.raises(TypeError, match="learns no policy"):
        wrapper.action_policy()
    wrapper.close()
