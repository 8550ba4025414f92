"""``comparisons.experiments.common.ClosestApproach`` asks the plant only for pairs closer than its running
minimum: the minimum it reports must be the one a query up to ``max_distance`` at every state gives, to the
bit — through contact (negative distances), far away (inf), and coming back."""

from __future__ import annotations

import math

import numpy as np

import robots
from comparisons.experiments.common import ClosestApproach


def test_running_minimum_equals_the_full_query_at_every_state():
    robot = robots.load("kuka_iiwa")
    rng = np.random.default_rng(0)
    with robots.BulletPlant(robot, dt=1e-3) as plant:
        sphere = plant.add_sphere((0.55, 0.0, 0.55), 0.07)
        lo, hi = robot.position_limits
        q0 = np.clip(np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0]), lo, hi)
        observer = ClosestApproach(plant, sphere)
        full = math.inf
        seen = []
        for k in range(60):
            # a random walk that sweeps the arm through the sphere and away from it
            q = np.clip(q0 + 0.6 * np.sin(0.15 * k + np.arange(7)) + 0.05 * rng.standard_normal(7), lo, hi)
            plant.reset(q, None, 0.0)
            d = plant.min_distance(sphere, max_distance=observer.max_distance)
            full = min(full, d)
            seen.append(d)
            observer.state(k, 0.0, q, np.zeros(7))
            assert observer.min_distance == full
        assert min(seen) < 0.0 < max(seen)  # the walk went through the sphere and out of it
    far = ClosestApproach.__new__(ClosestApproach)
    far.__init__(_FarPlant(), 0, max_distance=0.5)
    far.state(0, 0.0, q0, q0)
    assert far.min_distance == math.inf


class _FarPlant:
    """A plant whose obstacle is always beyond the query: the minimum stays inf."""

    def min_distance(self, obstacle, max_distance):
        assert 0.0 <= max_distance <= 0.5
        return math.inf
