"""``wbc.loop.run``, the one control loop: what observers see, and its fault policy."""

import dataclasses

import numpy as np
import pytest

import robots
from tasks import ExpertPDTask, FunctionTask, PosturePrior
from wbc.controller import WholeBodyController
from wbc.errors import InputError, SolverFailedError
from wbc.loop import Observer, run
from wbc.recorder import Recorder


@pytest.fixture(scope="module")
def planar7():
    return robots.load("planar7")


def q_start(robot):
    return np.full(robot.nv, 0.3)


class Log(Observer):
    """Everything a run shows, in order."""

    def __init__(self):
        self.events = []

    def state(self, k, t, q, qd):
        self.events.append(("state", k, t, q.copy(), qd.copy()))

    def step(self, k, step, q, qd):
        self.events.append(("step", k, step.t, q.copy(), qd.copy()))

    def end(self, rollout):
        self.events.append(("end", rollout))

    def kinds(self):
        return [e[0] for e in self.events]

    def states(self):
        return [e for e in self.events if e[0] == "state"]


class FaultyPlant(robots.KinematicPlant):
    """A kinematic plant that misbehaves at one step: raises ``error``, or returns a non-finite state."""

    def __init__(self, robot, at, error=None, dt=1e-2):
        super().__init__(robot, dt=dt)
        self.at, self.error = at, error

    def step_acceleration(self, qdd):
        q, qd = super().step_acceleration(qdd)
        if self.steps - 1 == self.at:
            if self.error is not None:
                raise self.error
            qd = qd.copy()
            qd[0] = np.nan
        return q, qd


def controller(robot, *tasks):
    ee = ExpertPDTask(robot, "ee", target=[2.0, 3.0], kp=25.0, kd=10.0, cov=1e-4, coords="xy")
    return WholeBodyController(robot, PosturePrior(q_start(robot), kp=1.0, cov=10.0), [ee, *tasks], "bayes")


def failing_at(k, error, dt=1e-2):
    def task(robot, q, qd, t):
        if t > (k - 0.5) * dt:
            raise error
        return np.zeros((1, robot.nv)), [0.0], [[1.0]]

    return FunctionTask("sensor", task)


def test_observers_see_every_state_start_and_end_included_and_every_step_in_order(planar7):
    log = Log()
    plant = robots.KinematicPlant(planar7, dt=1e-2)
    out = run(controller(planar7), plant, q_start(planar7), None, 0.05, mode="acceleration", t0=1.0, observers=[log])
    assert out.ok and out.steps == 5 and out.reason == "completed"
    assert log.kinds() == ["state", "step"] * 5 + ["state", "end"]
    states = log.states()
    assert [e[1] for e in states] == list(range(6))
    assert [e[2] for e in states] == [1.0 + k * 1e-2 for k in range(6)]   # t_k = t0 + k dt, not accumulated
    np.testing.assert_array_equal(states[0][3], q_start(planar7))
    np.testing.assert_array_equal(states[0][4], np.zeros(planar7.nv))
    np.testing.assert_array_equal(states[-1][3], plant.q)                 # the last state is the plant's
    np.testing.assert_array_equal(out.q, plant.q)
    assert out.t_end == states[-1][2]
    for e, s in zip([e for e in log.events if e[0] == "step"], states):    # a step is computed from its state
        assert e[1] == s[1] and e[2] == s[2]
        np.testing.assert_array_equal(e[3], s[3])
    assert log.events[-1][1] is out


def test_a_project_error_stops_the_run_and_keeps_the_recording(planar7):
    log, rec = Log(), Recorder()
    ctrl = controller(planar7, failing_at(3, SolverFailedError("the sensor's QP gave up")))
    out = run(ctrl, robots.KinematicPlant(planar7, dt=1e-2), q_start(planar7), None, 0.1, rec, mode="acceleration",
              observers=[log])
    assert not out.ok and out.steps == 3
    assert out.reason == "stopped at t = 0.0300 s (step 3): SolverFailedError: the sensor's QP gave up"
    assert len(rec) == 3 and log.kinds()[-2:] == ["state", "end"]
    assert log.states()[-1][1] == 3 and out.t_end == log.states()[-1][2]
    np.testing.assert_array_equal(out.q, log.states()[-1][3])


def test_any_other_exception_is_a_defect_and_propagates_with_the_step_it_was_raised_at(planar7):
    rec = Recorder()
    ctrl = controller(planar7, failing_at(4, KeyError("sensor dropped out")))
    with pytest.raises(KeyError, match="sensor dropped out") as info:
        run(ctrl, robots.KinematicPlant(planar7, dt=1e-2), q_start(planar7), None, 0.1, rec, mode="acceleration")
    assert any("t = 0.0400 s (step 4)" in note for note in info.value.__notes__)
    assert len(rec) == 4  # the steps before it are kept


def test_a_plant_refusing_a_command_stops_the_run_but_a_defect_in_the_plant_propagates(planar7):
    ctrl = controller(planar7)
    out = run(ctrl, FaultyPlant(planar7, at=2, error=InputError("joint 3 beyond its limit")), q_start(planar7), None,
              0.1, mode="acceleration")
    assert not out.ok and out.steps == 2
    assert out.reason == "the plant failed at t = 0.0200 s (step 2): InputError: joint 3 beyond its limit"
    with pytest.raises(AttributeError):
        run(ctrl, FaultyPlant(planar7, at=2, error=AttributeError("no such link")), q_start(planar7), None, 0.1,
            mode="acceleration")


def test_a_non_finite_plant_state_stops_the_run_and_is_not_observed(planar7):
    log = Log()
    out = run(controller(planar7), FaultyPlant(planar7, at=2), q_start(planar7), None, 0.1, mode="acceleration",
              observers=[log])
    assert not out.ok and out.steps == 3  # the plant applied three commands, the third gave NaN
    assert out.reason == "the plant state became non-finite at t = 0.0300 s (after step 2)"
    states = log.states()
    assert [e[1] for e in states] == [0, 1, 2]
    assert all(np.isfinite(e[4]).all() for e in states)
    assert np.isfinite(out.qd).all() and out.t_end == states[-1][2]


def test_a_non_finite_command_never_reaches_the_plant(planar7):
    class Counting(robots.KinematicPlant):
        sent = 0

        def step_acceleration(self, qdd):
            self.sent += 1
            return super().step_acceleration(qdd)

    class NaNAfter(WholeBodyController):
        def step(self, q, qd, t):
            step = super().step(q, qd, t)
            return dataclasses.replace(step, qdd=np.full(self.robot.nv, np.nan)) if t > 0.015 else step

    ee = ExpertPDTask(planar7, "ee", target=[2.0, 3.0], coords="xy")
    ctrl = NaNAfter(planar7, PosturePrior(q_start(planar7)), [ee], "bayes")
    plant = Counting(planar7, dt=1e-2)
    out = run(ctrl, plant, q_start(planar7), None, 0.1, mode="acceleration")
    assert not out.ok and plant.sent == out.steps == 2
    assert out.reason == "stopped at t = 0.0200 s (step 2): WbcError: the controller produced a non-finite acceleration"


def test_a_fast_but_finite_state_is_not_judged_by_the_loop(planar7):
    """No divergence guard: |q̇| far beyond 1e3 rad/s is the plant's and the tasks' business, not the loop's."""
    pull = WholeBodyController(planar7, PosturePrior(q_start(planar7) + 1.0, kp=1e9, cov=1e-6), [], "bayes",
                               limits=None)
    out = run(pull, robots.KinematicPlant(planar7, dt=1e-3), q_start(planar7), None, 0.003, mode="acceleration")
    assert out.ok and out.steps == 3 and np.abs(out.qd).max() > 1e3


@pytest.mark.parametrize("duration", [-0.1, float("nan"), "1"])
def test_a_bad_duration_is_refused(planar7, duration):
    with pytest.raises(InputError, match="duration"):
        run(controller(planar7), robots.KinematicPlant(planar7, dt=1e-2), q_start(planar7), None, duration,
            mode="acceleration")


def test_an_observers_own_error_propagates_it_is_not_a_fault_of_the_rollout(planar7):
    class Broken(Observer):
        def step(self, k, step, q, qd):
            if k == 2:
                raise SolverFailedError("the observer's own bug")

    with pytest.raises(SolverFailedError, match="the observer's own bug"):
        run(controller(planar7), robots.KinematicPlant(planar7, dt=1e-2), q_start(planar7), None, 0.1,
            mode="acceleration", observers=[Broken()])
