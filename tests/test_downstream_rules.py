"""The downstream tasks' second edition: rules that need switching, checked against the
shortcuts known to us (each must stay at or below SHORTCUT_BAR of the segments)."""

import gymnasium as gym
import numpy as np
import pytest

import skilllib  # noqa: F401  (registers the tasks)
from skilllib.downstream import task_ids
from skilllib.downstream.shortcuts import SHORTCUT_BAR, scripted_shortcuts, shortcut_success
from skilllib.downstream.tasks_v1 import (
    CartPolePositionScheduleV1,
    HalfCheetahVelocityScheduleV1,
    MountainCarWaypointsV1,
    PendulumModeScheduleV1,
)

DENSE_V1 = [t for t in task_ids(1) if "Sparse" not in t]  # sparse twins: the same success
SEEDS = range(1000, 1020)  # held-out-like seeds, fixed so the figures are the same each run


def _run_to_the_end(task_id, policy_name="random-actions"):
    env = gym.make(task_id)
    policy = scripted_shortcuts(env.unwrapped, seed=0)[policy_name]
    obs, _ = env.reset(seed=3)
    clocks = [obs[-1]]
    steps = 0
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs[None])[0])
        clocks.append(obs[-1])  # every -v1 observation ends with the episode's share left
        steps += 1
        if terminated or truncated:
            env.close()
            return terminated, truncated, info, np.array(clocks), steps


@pytest.mark.parametrize("task_id", task_ids(1))
def test_every_second_edition_end_is_terminated_and_the_episode_clock_is_observed(task_id):
    policy = "balance-centre" if "CartPole" in task_id else "random-actions"
    terminated, truncated, info, clocks, steps = _run_to_the_end(task_id, policy)
    assert terminated and not truncated and "success" in info
    horizon = gym.make(task_id).unwrapped.horizon
    # the episode's share left: 1 at reset, down by 1/horizon each step
    np.testing.assert_allclose(clocks, 1.0 - np.arange(steps + 1) / horizon, atol=1e-6)


def test_first_edition_ids_keep_their_rules():
    env = gym.make("skilllib/PendulumModeSchedule-v0")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3 + 3 + 1,)  # one clock
    ended = None
    for _ in range(600):
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            ended = (terminated, truncated)
            break
    assert ended == (False, True)  # the first edition's ending, kept for old reports


def _windows_disjoint(task, states):
    """How many targets each state meets, at most (the task's per-step measure)."""
    met = np.array([[bool(task.measure(s, t)) for t in task.targets] for s in states])
    return int(met.sum(axis=1).max())


def test_halfcheetah_windows_are_disjoint_and_a_gait_per_sign_meets_a_quarter():
    task = HalfCheetahVelocityScheduleV1()
    tol = task.tolerance
    gaps = np.diff(sorted(task.targets))
    assert gaps.min() > 2 * tol, "two targets share a success window"
    # a fixed gait per sign meets one target per sign: the best pair's share of the segments
    counts = dict.fromkeys(task.targets, 0)
    for seed in range(200):
        task.reset(seed=seed)
        for t in task._schedule:
            counts[t] += 1
    total = sum(counts.values())
    best = max(counts[p] + counts[n] for p in task.targets if p > 0
               for n in task.targets if n < 0) / total
    assert best <= SHORTCUT_BAR, best


def test_pendulum_modes_and_mountaincar_waypoints_are_disjoint():
    pendulum = PendulumModeScheduleV1()
    angles = np.linspace(-np.pi, np.pi, 41)
    speeds = np.linspace(-8, 8, 161)
    states = [np.array([np.cos(a), np.sin(a), w]) for a in angles for w in speeds]
    assert _windows_disjoint(pendulum, states) == 1
    car = MountainCarWaypointsV1()
    met = [[car.reached((x, v), t) for t in car.targets]
           for x in np.linspace(-1.2, 0.6, 91) for v in np.linspace(-0.07, 0.07, 29)]
    assert np.array(met).sum(axis=1).max() == 1
    cart = CartPolePositionScheduleV1()
    assert np.diff(sorted(cart.targets)).min() > 2 * 0.2


def test_mountaincar_draws_its_hills_per_episode_and_parks_between():
    car = MountainCarWaypointsV1()
    schedules = set()
    for seed in range(300):
        car.reset(seed=seed)
        schedules.add(tuple(car._schedule))
        assert car._schedule[1::2] == [car.PARK] * (car.n_waypoints // 2)
    assert len(schedules) == 2 ** (car.n_waypoints // 2)  # every order of hills occurs


def _read_the_side(obs):
    # the one-side controllers of the shortcuts, chosen by the side the waypoint names
    from skilllib.downstream.shortcuts import _flag, _hill_or_park, _left_hill

    x, v = obs[:, 0], obs[:, 1]
    hill = np.where(obs[:, 2] < 0, _left_hill(x, v), _flag(x, v))
    return _hill_or_park(lambda x, v: hill, MountainCarWaypointsV1.VALLEY)(obs)


def test_mountaincar_is_solved_by_reading_the_side_and_a_wrong_turn_ends_it():
    from skilllib.downstream import run_episodes

    make = lambda: gym.make("skilllib/MountainCarWaypoints-v1")  # noqa: E731
    assert run_episodes(make, _read_the_side, SEEDS[:5])["success"] == [1.0] * 5
    # the opposite side every time: the first hill reached is the wrong one, and that ends it
    env = make()
    obs, _ = env.reset(seed=0)
    wrong = lambda o: _read_the_side(o * np.array([1, 1, -1, 1, 1], np.float32))  # noqa: E731
    for step in range(env.unwrapped.horizon):  # noqa: B007 (read after the loop)
        obs, _, terminated, truncated, info = env.step(wrong(obs[None])[0])
        if terminated:
            break
    assert terminated and not truncated and info["wrong_hill"] and info["success"] == 0.0
    assert info["segment_success"] is False and step < env.unwrapped.horizon - 1


@pytest.mark.parametrize("task_id", DENSE_V1)
def test_no_known_shortcut_passes_a_second_edition_task(task_id):
    seeds = SEEDS[:8] if "HalfCheetah" in task_id else SEEDS  # MuJoCo: fewer, the same rule
    scores = shortcut_success(task_id, seeds)
    assert len(scores) >= 4  # random actions and the constants at least
    assert max(scores.values()) <= SHORTCUT_BAR, scores


@pytest.mark.parametrize("task_id", ["skilllib/MountainCarWaypoints-v0",
                                     "skilllib/PendulumModeSchedule-v0"])
def test_the_first_editions_rules_let_the_energy_pump_pass(task_id):
    # the check above can fail: under the first edition's rules the pump clears the bar
    assert shortcut_success(task_id, SEEDS)["energy-pump"] > SHORTCUT_BAR


#: each built-in second-edition task's rules (SwitchingTask.rules), as a digest: the benchmark
#: keys a built-in task's saved jobs by its id alone, so a change here is a new edition
RULES_V1 = {
    "skilllib/HalfCheetahVelocitySchedule-v1": "0021fdbf010934ab",
    "skilllib/HalfCheetahVelocityScheduleSparse-v1": "a3105a9ae76481eb",
    "skilllib/CartPolePositionSchedule-v1": "8c03823cc4bfb5e0",
    "skilllib/CartPolePositionScheduleSparse-v1": "f34a8a40b32dd3e7",
    "skilllib/PendulumModeSchedule-v1": "b707594266a7b57f",
    "skilllib/PendulumModeScheduleSparse-v1": "a215f5f08add7cb7",
    "skilllib/MountainCarWaypoints-v1": "3e44cc3012c9eb4b",
    "skilllib/MountainCarWaypointsSparse-v1": "452a550962b9b8a3",
}


@pytest.mark.parametrize("task_id", task_ids(1))
def test_a_built_in_tasks_rules_are_fixed_by_its_id(task_id):
    import hashlib
    import json

    env = gym.make(task_id)
    rules = env.unwrapped.rules()
    env.close()
    digest = hashlib.sha256(json.dumps(rules, sort_keys=True).encode()).hexdigest()[:16]
    assert digest == RULES_V1[task_id], (
        f"{task_id}'s rules changed ({json.dumps(rules)}): saved benchmark jobs and reports "
        f"are keyed by the id, so changed rules are a new edition (-v2), not an edit of -v1")
