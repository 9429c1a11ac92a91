"""The downstream tasks' second edition (``skilllib/<Name>-v1``): rules that need switching.

The first edition's rules let shortcuts pass: overlapping success windows (HalfCheetah's
±0.5 / ±1 m/s with a 0.3 tolerance share [0.7, 0.8]), a fixed waypoint order that an energy
pump follows anyway (MountainCar), three modes of which one held alone meets a third
(Pendulum). Here every task's success windows are disjoint and there are enough targets that
each known shortcut — never switching, a constant action, a fixed gait per sign, an energy
pump, random actions — meets at most 0.3 of the segments (``skilllib.downstream.shortcuts``
writes them down; a test and every report measure them). Every ``-v1`` observation carries the
episode's share left after the segment's share left, and so every end (the schedule's, a fall,
time running out) is ``terminated``, never truncated.

- ``HalfCheetahVelocitySchedule-v1``: 4 segments of 250 steps, v* ∈ {±0.5, ±1, ±1.5, ±2} m/s,
  success when the mean ẋ over the last 100 steps is within 0.2 of v* (windows 0.1 apart, so a
  gait held per sign meets a quarter); feature v*/2; dense reward −|ẋ − v*|.
- ``CartPolePositionSchedule-v1``: the first edition's rules (x* ∈ {0, ±0.5, ±1}, within 0.2:
  disjoint), the second edition's observation and ending.
- ``PendulumModeSchedule-v1``: 5 segments of 150 steps, modes {spin counter-clockwise slowly,
  fast, clockwise slowly, fast, hang still}: slow is 1.5 ≤ σ·θ̇ ≤ 3.5, fast σ·θ̇ ≥ 4.5 (σ the
  mode's sign), still cos θ ≤ −0.9 and |θ̇| ≤ 0.5, each on ≥ 80 % of the segment's last 50
  steps; features one-hot (5); dense reward 1 − |θ̇ − θ̇*| / 4 toward the band's middle (3σ slow,
  6σ fast), and hang still's −cos θ − min(|θ̇|, 3)/3.
- ``MountainCarWaypoints-v1``: 2500 steps, ten waypoints in order: five hills, each drawn per
  episode (the left hill x ≤ −1.0 or the flag x ≥ 0.45), a park after each, being in the valley
  (|x + 0.52| ≤ 0.1) with |v| ≤ 0.005: a pump passes the valley fast and never parks. While a
  hill is sought, reaching the other one ends the episode (a wrong turn): a policy that reads
  whether a hill or a park is sought but not which hill (a pump, one side always, a fixed order
  of sides) meets the first hills only while the draws happen to match, (1 − 2⁻⁵)/5 ≈ 0.19 of
  the waypoints in expectation. Features (the waypoint: −1 left hill, 0 park, +1 flag) and
  clocks (the share of waypoints reached, then the episode's share left: every ``-v1``
  observation ends with it); sparse +1 per waypoint reached in order, dense adds a
  potential-based shaping toward the waypoint sought (the park's: toward the valley and toward
  rest).
"""

from __future__ import annotations

import math

import numpy as np

from skilllib.downstream.tasks import (
    CartPolePositionSchedule,
    HalfCheetahVelocitySchedule,
    MountainCarWaypoints,
    PendulumModeSchedule,
)

__all__ = [
    "TASKS_V1",
    "CartPolePositionScheduleV1",
    "HalfCheetahVelocityScheduleV1",
    "MountainCarWaypointsV1",
    "PendulumModeScheduleV1",
]


class HalfCheetahVelocityScheduleV1(HalfCheetahVelocitySchedule):
    """Run at a scheduled forward velocity, eight targets, disjoint windows (module docstring)."""

    edition = 1
    targets = (-2.0, -1.5, -1.0, -0.5, 0.5, 1.0, 1.5, 2.0)
    tolerance = 0.2

    def features(self, target):
        return np.array([target / 2.0], dtype=np.float32)


class CartPolePositionScheduleV1(CartPolePositionSchedule):
    """The first edition's rules, the second edition's observation and ending."""

    edition = 1


class PendulumModeScheduleV1(PendulumModeSchedule):
    """Spin either way slowly or fast, or hang still, five segments of 150 (module docstring)."""

    edition = 1
    horizon, segment_steps = 750, 150
    MODES = ("spin counter-clockwise slowly", "spin counter-clockwise fast",
             "spin clockwise slowly", "spin clockwise fast", "hang still")
    targets = (0, 1, 2, 3, 4)
    feature_low, feature_high = (0.0,) * 5, (1.0,) * 5
    slow, fast = (1.5, 3.5), 4.5

    def features(self, target):
        return np.eye(5, dtype=np.float32)[target]

    def _sign(self, target) -> float:
        return 1.0 if target in (0, 1) else -1.0

    def measure(self, obs, target):
        cos, velocity = float(obs[0]), float(obs[2])
        if target == 4:
            return cos <= -0.9 and abs(velocity) <= 0.5
        speed = self._sign(target) * velocity
        if target in (0, 2):
            return self.slow[0] <= speed <= self.slow[1]
        return speed >= self.fast

    def dense_reward(self, prev_obs, obs, target):
        cos, velocity = float(obs[0]), float(obs[2])
        if target == 4:
            return -cos - min(abs(velocity), 3.0) / 3.0
        wanted = self._sign(target) * (3.0 if target in (0, 2) else 6.0)
        return 1.0 - abs(velocity - wanted) / 4.0


class MountainCarWaypointsV1(MountainCarWaypoints):
    """Five hills, each drawn per episode, a park after each; the wrong hill ends the episode
    (module docstring)."""

    edition = 1
    horizon = 2500  # a scripted controller that reads the side meets all ten in <= 1534 steps
    n_waypoints = 10
    PARK = 0.0  # the valley: -pi/6 is the bottom of the sine-shaped track
    VALLEY, NEAR, STILL = -math.pi / 6, 0.1, 0.005
    targets = (-1.0, 0.0, 0.45)
    HILLS = (-1.0, 0.45)

    def draw_schedule(self):
        hills = [self.HILLS[self.np_random.integers(2)] for _ in range(self.n_waypoints // 2)]
        return [w for hill in hills for w in (hill, self.PARK)]

    def step(self, action):
        target, segment = self._schedule[self._segment], self._segment
        obs, reward, terminated, truncated, info = super().step(action)
        other = self.HILLS[1] if target == self.HILLS[0] else self.HILLS[0]
        if (not terminated and target != self.PARK and self._segment == segment
                and self.reached(self._base_obs, other)):
            # a wrong turn: the other hill while this one is sought ends the episode
            terminated = True
            info = {**info, "segment_success": False, "wrong_hill": True,
                    "success": sum(self._successes) / self.n_waypoints}
        return obs, reward, terminated, truncated, info

    def features(self, target):
        return np.array([0.0 if target == self.PARK else -1.0 if target < 0 else 1.0],
                        dtype=np.float32)

    def _obs(self):
        segment = min(self._segment, self.n_waypoints - 1)
        clocks = [self._segment / self.n_waypoints, max(1.0 - self._t / self.horizon, 0.0)]
        return np.concatenate([np.asarray(self._base_obs, np.float32),
                               self.features(self._schedule[segment]), clocks]
                              ).astype(np.float32)

    def reached(self, obs, target):
        if target == self.PARK:
            x, v = float(obs[0]), float(obs[1])
            return abs(x - self.VALLEY) <= self.NEAR and abs(v) <= self.STILL
        return super().reached(obs, target)

    def _potential(self, obs, target) -> float:
        x, v = float(obs[0]), float(obs[1])
        if target == self.PARK:
            return -abs(x - self.VALLEY) / self.width - abs(v) / 0.07
        return -abs(x - target) / self.width

    def dense_reward(self, prev_obs, obs, target):
        shaping = self._potential(obs, target) - self._potential(prev_obs, target)
        return float(self.reached(obs, target)) + shaping

#: the second edition's tasks, by the name they share with the first
TASKS_V1 = {"HalfCheetahVelocitySchedule": HalfCheetahVelocityScheduleV1,
            "CartPolePositionSchedule": CartPolePositionScheduleV1,
            "PendulumModeSchedule": PendulumModeScheduleV1,
            "MountainCarWaypoints": MountainCarWaypointsV1}
