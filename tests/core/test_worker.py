"""Learning beside the env: the same run bit for bit, errors in the caller, thread limits."""

from __future__ import annotations

import copy
import dataclasses
import pickle
import threading
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

from tips_gym import FeedbackSpace, TIPSWrapper
from tips_gym.core.worker import Lane, torch_threads
from tips_gym.study.bench import PointMassEnv


class RandomFeedback:
    """Non-zero feedback on a seeded ``rate`` of the steps (default half)."""

    def __init__(self, k: int, seed: int, rate: float = 0.5) -> None:
        self.k, self.rate = k, rate
        self.rng = np.random.default_rng(seed)

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        pass

    def __call__(self, obs: Any, action: Any, info: dict[str, Any]) -> np.ndarray:
        if self.rng.random() >= self.rate:
            return np.zeros(self.k, dtype=np.int8)
        h = self.rng.integers(-1, 2, size=self.k).astype(np.int8)
        h[self.rng.integers(self.k)] = 1
        return h

    def close(self) -> None:
        pass


def _wrapper(env_id: str, overlap: bool, source: Any = None, **settings: Any) -> TIPSWrapper:
    if env_id == "point-mass":
        env: gym.Env[Any, Any] = gym.wrappers.TimeLimit(PointMassEnv(max_steps=60), 60)
        space, error = FeedbackSpace.from_indices([2, 3]), 0.02
    else:
        env = gym.make("CartPole-v1")
        space, error = FeedbackSpace.from_indices([3]), 0.1
    wrapper = TIPSWrapper(
        env, source or RandomFeedback(space.k, seed=7), space, error, n_action_samples=64,
        n_exploration_steps=200, fdm_initial_updates=50, fdm_updates_per_episode=40,
        fdm_hidden=(16,), policy_hidden=(16,), batch_size=8, t_update=3, seed=3,
        progress=False, **settings,
    )  # fmt: skip
    wrapper.overlap = overlap
    return wrapper


def _teach(wrapper: TIPSWrapper, episodes: int) -> tuple[list[dict[str, Any]], list[Any]]:
    rows, actions = [], []
    for episode in range(episodes):
        obs, _ = wrapper.reset(seed=episode)
        done = False
        while not done:
            obs, _, terminated, truncated, info = wrapper.step(wrapper.predict(obs)[0])
            actions.append(np.asarray(info["tips"]["action"]).tolist())
            done = terminated or truncated
        rows.append(dict(wrapper.last_episode))
    return rows, actions


def _flat(state: Any, prefix: str = "") -> dict[str, Any]:
    """Every leaf of a checkpoint, keyed by its path."""
    if isinstance(state, dict):
        out: dict[str, Any] = {}
        for key, value in state.items():
            out.update(_flat(value, f"{prefix}/{key}"))
        return out
    if isinstance(state, list | tuple):
        out = {}
        for i, value in enumerate(state):
            out.update(_flat(value, f"{prefix}/{i}"))
        return out
    return {prefix: state}


def _assert_same(a: Any, b: Any) -> None:
    left, right = _flat(a), _flat(b)
    assert left.keys() == right.keys()
    for key, x in left.items():
        y = right[key]
        if isinstance(x, torch.Tensor):
            assert torch.equal(x, y), key
        elif isinstance(x, np.ndarray):
            assert np.array_equal(x, y), key
        else:
            assert x == y or (x != x and y != y), key


@pytest.mark.parametrize(
    ("env_id", "settings"),
    [
        ("point-mass", {}),
        ("cartpole", {}),
        ("point-mass", {"fdm_members": 2}),
        ("point-mass", {"fdm_updates_per_step": 3}),
        (
            "point-mass",
            {"fdm_members": 3, "horizon": 3, "uncertainty_weight": 0.5, "proximity_weight": 0.1},
        ),
    ],
    ids=["box", "discrete", "ensemble", "spread", "rollout-objective"],
)
def test_a_run_is_the_same_bit_for_bit_with_and_without_overlap(
    env_id: str, settings: dict[str, Any]
) -> None:
    runs, ahead = [], []
    for overlap in (True, False):
        wrapper = _wrapper(env_id, overlap, **settings)
        rows, actions = _teach(wrapper, 3)
        runs.append((rows, actions, wrapper.state_dict()))
        ahead.append(wrapper.models.realiser.prepared_ahead)
        wrapper.close()
    assert ahead[0] > 0 and ahead[1] == 0  # the overlapping run used predictions made ahead
    (rows_a, actions_a, state_a), (rows_b, actions_b, state_b) = runs
    assert actions_a == actions_b
    _assert_same(rows_a, rows_b)
    _assert_same(state_a, state_b)
    assert any(r["feedback_steps"] for r in rows_a)
    spread = bool(settings.get("fdm_updates_per_step"))
    assert all(np.isfinite(r["policy_loss"]) for r in rows_a)
    assert all(np.isfinite(r["fdm_loss"]) for r in rows_a[spread:])  # spread: none in the 1st


@pytest.mark.parametrize("idle", ["hold", "state"])
def test_state_teleoperation_is_the_same_bit_for_bit_with_and_without_overlap(idle: str) -> None:
    from tips_gym.methods.teleoperation import StateTeleopWrapper

    runs = []
    for overlap in (True, False):
        space = FeedbackSpace.from_indices([2, 3])
        wrapper = StateTeleopWrapper(
            gym.wrappers.TimeLimit(PointMassEnv(max_steps=40), 40), RandomFeedback(2, seed=7),
            space, 0.02, n_action_samples=64, idle=idle, n_exploration_steps=200,
            fdm_initial_updates=50, fdm_updates_per_episode=40, fdm_hidden=(16,), seed=3,
            progress=False,
        )  # fmt: skip
        wrapper.models.overlap = overlap
        actions = []
        for episode in range(2):
            wrapper.reset(seed=episode)
            done = False
            while not done:
                *_, terminated, truncated, info = wrapper.step(None)
                actions.append(np.asarray(info["tips"]["action"]).tolist())
                done = terminated or truncated
        runs.append((actions, wrapper.state_dict(), wrapper.models.realiser.prepared_ahead))
        wrapper.close()
    (actions_a, state_a, ahead_a), (actions_b, state_b, ahead_b) = runs
    assert actions_a == actions_b
    _assert_same(state_a, state_b)
    assert ahead_b == 0 and (ahead_a > 0) == (idle == "hold")  # hold() selects itself


def test_the_learning_runs_on_threads_of_its_own_when_it_overlaps() -> None:
    wrapper = _wrapper("point-mass", True)
    seen: set[str] = set()
    step = wrapper.models.imitator.learner.step

    def spy(*args: Any) -> float:
        seen.add(threading.current_thread().name)
        return step(*args)

    wrapper.models.imitator.learner.step = spy  # type: ignore[method-assign]
    _teach(wrapper, 1)
    assert seen and all(name.startswith("tips-policy") for name in seen)
    wrapper.overlap = False
    seen.clear()
    _teach(wrapper, 1)
    assert seen == {threading.current_thread().name}
    wrapper.close()


def test_after_a_step_with_feedback_the_next_selection_is_prepared_beside_the_loop() -> None:
    counts = []
    for overlap in (True, False):
        wrapper = _wrapper("point-mass", overlap, source=RandomFeedback(2, seed=7, rate=1.0))
        threads: set[str] = set()
        prepare = wrapper.models.realiser.selector.prepare

        def spy(*args: Any, prepare: Any = prepare, threads: set[str] = threads) -> Any:
            threads.add(threading.current_thread().name)
            return prepare(*args)

        wrapper.models.realiser.selector.prepare = spy  # type: ignore[method-assign]
        rows, _ = _teach(wrapper, 2)
        counts.append(wrapper.models.realiser.prepared_ahead)
        wrapper.close()
        assert sum(r["feedback_steps"] for r in rows) == 120  # every step selects
    # each episode's first step has no step before it; a run that does not overlap
    # selects at once
    assert counts == [120 - 2, 0]
    assert threads == {threading.current_thread().name}  # the last run's: inline


@pytest.mark.parametrize("change", ["generator", "fdm"])
def test_predictions_made_ahead_are_not_used_once_what_they_came_from_changed(
    change: str,
) -> None:
    actions = []
    for overlap in (True, False):
        wrapper = _wrapper("point-mass", overlap, source=RandomFeedback(2, seed=7, rate=1.0))
        realiser = wrapper.models.realiser
        obs, _ = wrapper.reset(seed=0)
        taken = []
        for i in range(30):
            if i % 3 == 2:
                if change == "generator":
                    torch.rand(1, generator=realiser.generator)  # another draw in between
                else:
                    with torch.no_grad():
                        next(wrapper.fdm.parameters()).add_(0.01)  # the user changes it
            before = realiser.prepared_ahead
            obs, *_, info = wrapper.step(wrapper.predict(obs)[0])
            taken.append(realiser.prepared_ahead - before)
            actions.append(np.asarray(info["tips"]["action"]).tolist())
        wrapper.close()
        if overlap:
            assert taken[1:] == [0 if i % 3 == 2 else 1 for i in range(1, 30)]
    assert actions[:30] == actions[30:]


def test_an_error_in_the_background_is_raised_in_the_caller() -> None:
    wrapper = _wrapper("point-mass", True)
    obs, _ = wrapper.reset(seed=0)

    def broken(*args: Any) -> float:
        raise FloatingPointError("the policy update failed")

    wrapper.models.imitator.learner.step = broken  # type: ignore[method-assign]
    with pytest.raises(FloatingPointError, match="policy update failed"):
        for _ in range(20):
            obs, *_ = wrapper.step(wrapper.predict(obs)[0])


class EpisodeFeedback(RandomFeedback):
    """Feedback drawn afresh each episode from the episode's first observation."""

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        self.rng = np.random.default_rng(int(1e6 * abs(float(np.asarray(obs).ravel()[0]))))


@pytest.mark.parametrize(
    ("updates", "expected"), [(40, [3] * 13 + [1]), (400, [3] * 60)], ids=["whole", "cut-short"]
)
def test_a_spread_update_gives_a_few_gradient_steps_a_step(
    updates: int, expected: list[int]
) -> None:
    wrapper = _wrapper("point-mass", True, fdm_updates_per_step=3)
    wrapper.models.realiser.settings = dataclasses.replace(
        wrapper.models.realiser.settings, fdm_updates_per_episode=updates
    )
    sizes: list[int] = []
    steps = wrapper.models.realiser.learner.steps

    def spy(batches: Any, *args: Any, **kwargs: Any) -> None:
        if isinstance(batches, list):  # not the model-learning phase's generator
            sizes.append(len(batches))
        steps(batches, *args, **kwargs)

    wrapper.models.realiser.learner.steps = spy  # type: ignore[method-assign]
    rows, _ = _teach(wrapper, 2)  # 60-step episodes: the 2nd gives the 1st's update
    wrapper.close()
    assert sizes == expected and np.isnan(rows[0]["fdm_loss"])
    assert np.isfinite(rows[1]["fdm_loss"])


def test_a_spread_update_never_queues_more_than_one_steps_worth() -> None:
    wrapper = _wrapper("point-mass", True, source=RandomFeedback(2, seed=7, rate=0.1),
                       fdm_updates_per_step=2)  # fmt: skip
    lane = wrapper.models.realiser.lane
    obs, _ = wrapper.reset(seed=0)
    queued = []
    for _ in range(150):  # two and a half 60-step episodes: mostly steps without feedback
        obs, _, terminated, truncated, _ = wrapper.step(wrapper.predict(obs)[0])
        queued.append(lane.queued)
        if terminated or truncated:
            obs, _ = wrapper.reset()
    wrapper.close()
    # this step's gradient steps, an episode's loss and the next selection's predictions
    assert max(queued) <= 3  # not a pile
    assert max(queued) >= 1  # the lane was used


def test_a_spread_run_resumed_from_an_episode_end_goes_on_as_it_would_have(
    tmp_path: Any,
) -> None:
    def teach(wrapper: TIPSWrapper, episodes: range) -> list[Any]:
        actions = []
        for episode in episodes:
            obs, _ = wrapper.reset(seed=episode)
            done = False
            while not done:
                obs, _, terminated, truncated, info = wrapper.step(wrapper.predict(obs)[0])
                actions.append(np.asarray(info["tips"]["action"]).tolist())
                done = terminated or truncated
        return actions

    settings = {"fdm_updates_per_step": 3}
    whole = _wrapper("point-mass", True, EpisodeFeedback(2, seed=0), **settings)
    expected = teach(whole, range(3))
    first = _wrapper("point-mass", True, EpisodeFeedback(2, seed=0), **settings)
    got = teach(first, range(2))
    first.save(tmp_path / "at-2.pt")
    env = gym.wrappers.TimeLimit(PointMassEnv(max_steps=60), 60)
    resumed = TIPSWrapper.load(
        tmp_path / "at-2.pt", env, EpisodeFeedback(2, seed=0), FeedbackSpace.from_indices([2, 3])
    )
    got += teach(resumed, range(2, 3))
    assert got == expected
    _assert_same(resumed.state_dict(), whole.state_dict())


def test_a_checkpoint_waits_for_the_update_after_an_episode() -> None:
    wrapper = _wrapper("point-mass", True)
    _teach(wrapper, 1)
    inline = _wrapper("point-mass", False)
    _teach(inline, 1)
    # the end of the next episode submits an FDM update; state_dict must contain it
    for w in (wrapper, inline):
        obs, _ = w.reset(seed=1)
        done = False
        while not done:
            obs, _, terminated, truncated, _ = w.step(w.predict(obs)[0])
            done = terminated or truncated
    _assert_same(wrapper.state_dict(), inline.state_dict())
    assert not any(lane.busy for lane in wrapper.models.lanes)


def test_a_wrapper_with_pending_learning_pickles_and_copies() -> None:
    wrapper = _wrapper("point-mass", True)
    obs, _ = wrapper.reset(seed=0)
    for _ in range(5):
        obs, *_ = wrapper.step(wrapper.predict(obs)[0])
    lanes = [pickle.loads(pickle.dumps(lane)) for lane in wrapper.models.lanes]
    assert [lane.overlap for lane in lanes] == [True, True]
    copied = copy.deepcopy(wrapper.models)
    assert copied.lanes[0] is not wrapper.models.lanes[0]
    assert torch.equal(next(copied.imitator.policy.parameters()), next(wrapper.policy.parameters()))


def test_lanes_run_jobs_in_order_and_inline_at_once() -> None:
    order: list[int] = []
    lane = Lane("test")
    for i in range(50):
        lane.submit(order.append, i)
    lane.join()
    assert order == list(range(50))
    inline = Lane("test", overlap=False)
    inline.submit(order.append, 99)
    assert order[-1] == 99
    with pytest.raises(ZeroDivisionError):
        inline.submit(lambda: 1 / 0)
    lane.close()


def test_jobs_given_in_a_held_block_start_when_it_ends_in_order() -> None:
    order: list[int] = []
    started = threading.Event()
    lane = Lane("test")
    lane.submit(order.append, 0)
    lane.join()
    with lane.held():
        lane.submit(order.append, 1)
        future = lane.submit(lambda: started.set() or 2)
        assert not started.wait(0.2)  # held: not started, although the lane is idle
        assert lane.queued == 2 and lane.busy
    assert future.result(timeout=5) == 2 and order == [0, 1]
    with lane.held():
        lane.submit(order.append, 3)
        lane.join()  # a join inside the block starts the held jobs and waits
        assert order == [0, 1, 3]
        lane.submit(order.append, 4)
        assert order == [0, 1, 3]
    lane.join()
    assert order == [0, 1, 3, 4]
    with lane.held():
        lane.submit(lambda: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        lane.join()
    inline = Lane("test", overlap=False)
    with inline.held():
        inline.submit(order.append, 5)
        assert order[-1] == 5  # an inline lane runs each job at once, held or not
    lane.close()


def test_a_step_starts_its_learning_only_once_it_has_given_all_of_it() -> None:
    wrapper = _wrapper("point-mass", overlap=True)
    imitator, realiser = wrapper.models.imitator, wrapper.models.realiser
    state = {"giving": False}
    starts: list[tuple[str, bool]] = []

    def spy(obj: Any, name: str, before: Any = None, after: Any = None) -> None:
        original = getattr(obj, name)

        def wrapped(*args: Any, **kwargs: Any) -> Any:
            if before is not None:
                before()
            out = original(*args, **kwargs)
            if after is not None:
                after()
            return out

        setattr(obj, name, wrapped)

    def giving() -> None:
        state["giving"] = True

    def given() -> None:
        state["giving"] = False

    for name, lane in (("policy", imitator.lane), ("fdm", realiser.lane)):
        spy(lane, "_start", before=lambda name=name: starts.append((name, state["giving"])))
    spy(imitator, "demonstrate", before=giving)
    spy(realiser, "record", before=giving)
    spy(imitator, "every_t_update", after=given)
    _teach(wrapper, 2)
    wrapper.close()
    assert {name for name, _ in starts} == {"policy", "fdm"}
    assert realiser.prepared_ahead > 0 and wrapper.models.imitator.demonstrations
    # no job a step gave started while the step was still giving its jobs
    assert not [start for start in starts if start[1]]


def test_torch_threads_limits_the_block_and_restores_the_caller() -> None:
    before = torch.get_num_threads()
    with torch_threads(1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before
    seen = []
    lane = Lane("threads", threads=1)
    lane.submit(lambda: seen.append(torch.get_num_threads()))
    lane.join()
    assert seen == [1]
    assert torch.get_num_threads() == before
    lane.close()


def test_the_wrapper_refuses_bad_overlap_and_thread_settings() -> None:
    wrapper = _wrapper("point-mass", True)
    with pytest.raises(TypeError, match="overlap must be True or False"):
        wrapper.overlap = 1  # type: ignore[assignment]
    with pytest.raises(ValueError, match="torch_threads must be None or an int >= 1"):
        wrapper.torch_threads = 0
    wrapper.torch_threads = None
    assert wrapper.torch_threads is None


def test_a_lane_keeps_its_limit_when_the_caller_changes_its_own() -> None:
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    seen: list[int] = []

    def job() -> None:
        x = torch.randn(64, 64, requires_grad=True)
        x.relu().sum().backward()
        seen.append(torch.get_num_threads())

    lane = Lane("keep", threads=1)
    try:
        for _ in range(50):
            with torch_threads(1):  # the caller's own limit, restored to 2 after each
                lane.submit(job)
        lane.join()
    finally:
        lane.close()
        torch.set_num_threads(before)
    assert set(seen) == {1}


@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="needs os.fork")
def test_a_forked_process_runs_the_jobs_on_a_thread_of_its_own() -> None:
    import multiprocessing

    lane = Lane("fork")
    lane.submit(int)  # the parent's thread exists
    lane.join()
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_in_child, args=(lane, queue))
    child.start()
    child.join(timeout=60)
    assert queue.get(timeout=5) == [1, 2]
    lane.close()


def _in_child(lane: Lane, queue: Any) -> None:
    out: list[int] = []
    lane.submit(out.append, 1)
    lane.submit(out.append, 2)
    lane.join()
    queue.put(out)
