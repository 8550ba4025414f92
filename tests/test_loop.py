"""``wbc.loop.run``, the one control loop: what observers see, and its fault policy."""

import dataclasses

import numpy as np
import pybullet as pb
import pytest

import robots
from tasks import ExpertPDTask, FunctionTask, PosturePrior
from wbc.controller import WholeBodyController
from wbc.errors import InputError, SolverFailedError
from wbc.loop import Observer, run
from tests.robots.test_plant import wheel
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

    ee = ExpertPDTask(planar7, "ee", target=[2.0, 3.0], kp=25.0, kd=10.0, coords="xy")  # within the effort limits
    ctrl = NaNAfter(planar7, PosturePrior(q_start(planar7)), [ee], "bayes")
    plant = Counting(planar7, dt=1e-2)
    out = run(ctrl, plant, q_start(planar7), None, 0.1, mode="acceleration")
    assert not out.ok and plant.sent == out.steps == 2
    assert out.reason == "stopped at t = 0.0200 s (step 2): WbcError: the controller produced a non-finite acceleration"


def pull(robot, kp=1e9):
    """A controller without limits that snaps every joint 1 rad away: speeds far past 10 rad/s within a few steps."""
    return WholeBodyController(robot, PosturePrior(q_start(robot) + 1.0, kp=kp, cov=1e-6), [], "bayes", limits=None)


def test_a_fast_but_finite_state_is_judged_against_the_limits_and_stops_the_run(planar7):
    """The loop judges what the plant did against the robot's limits: the first step's torque breaks the
    effort limit (the kinematic plant's torque is M q̈ + h), the state after it the position and speed limits."""
    log = Log()
    plant = robots.KinematicPlant(planar7, dt=1e-3)
    out = run(pull(planar7), plant, q_start(planar7), None, 0.003, mode="acceleration", observers=[log])
    assert not out.ok and out.steps == 1 and out.t_end == pytest.approx(1e-3)
    u = np.abs(plant.applied_torque)
    j = int(np.argmax(u))
    assert u[j] > 1000.0
    assert out.reason == (f"torque limit broken at t = 0.0000 s (step 0): {planar7.joint_names[j]} |u| = "
                          f"{u[j]:.6g} N·m against its effort limit 1000 N·m (ratio {u[j] / 1000:.4g}); "
                          f"also beyond: position, velocity")
    assert [e[1] for e in log.states()] == [0, 1]  # the state that broke the limits is observed, none after it
    np.testing.assert_array_equal(out.q, plant.q)
    h = out.health
    assert set(h.violations()) == {"position", "velocity", "torque"}
    v = h.checks["velocity"]
    jv = int(np.argmax(np.abs(out.qd)))
    assert (v.samples, v.beyond, v.first_t, v.first_joint) == (2, 1, pytest.approx(1e-3), planar7.joint_names[jv])
    assert v.first_value == pytest.approx(np.abs(out.qd).max()) and v.first_limit == 10.0
    assert h.checks["torque"].first_t == 0.0 and h.checks["torque"].samples == 1


def test_on_violation_record_runs_to_the_end_and_counts_every_violation(planar7):
    out = run(pull(planar7, kp=1e4), robots.KinematicPlant(planar7, dt=1e-3), q_start(planar7), None, 0.2,
              mode="acceleration", on_violation="record")
    assert out.steps == 200 and not out.ok and out.reason.startswith("torque limit broken at t = 0.0000 s (step 0)")
    v = out.health.checks["velocity"]
    assert v.samples == 201 and 0 < v.beyond < 201 and v.worst_ratio > 1.0
    assert out.health.reason == out.reason


def test_a_run_inside_the_limits_is_ok_and_its_record_says_how_close_it_came(planar7):
    rec = Recorder()
    out = run(controller(planar7), robots.KinematicPlant(planar7, dt=1e-2), q_start(planar7), None, 0.5, rec,
              mode="acceleration")
    assert out.ok and out.reason == "completed" and out.health.ok and out.health.violations() == []
    data = rec.arrays()
    v, tq = out.health.checks["velocity"], out.health.checks["torque"]
    # computed another way: from the recording (states 0..N-1) and the final state
    qd = np.vstack([data["qd"], out.qd])
    assert v.worst_ratio == pytest.approx(np.abs(qd / planar7.velocity_limits).max(), rel=1e-12)
    # the kinematic plant's applied torque is the inverse dynamics of what it integrated (= Eq. 14's u here)
    np.testing.assert_allclose(data["u_applied"], data["u"], rtol=1e-9, atol=1e-9)
    assert tq.worst_ratio == pytest.approx(np.abs(data["u_applied"] / planar7.torque_limits).max(), rel=1e-12)
    assert 0 < tq.worst_ratio < 1 and tq.beyond == tq.at_limit == 0 and tq.samples == 50
    tasks = out.health.tasks
    err = np.linalg.norm(data["task_error/ee_expert"], axis=1)
    assert tasks["ee_expert"].worst_error == pytest.approx(err.max(), rel=1e-12)
    assert tasks["ee_expert"].worst_error_t == pytest.approx(data["t"][np.argmax(err)])
    assert tasks["ee_expert"].worst_condition == pytest.approx(data["cond/ee_expert"].max(), rel=1e-12)
    assert tasks["ee_expert"].incompatible_steps == int(data["incompatible/ee_expert"].sum())
    assert tasks["ee_expert"].steps == 50  # with a sink, the diagnostics of every step
    quiet = run(controller(planar7), robots.KinematicPlant(planar7, dt=1e-2), q_start(planar7), None, 0.5,
                mode="acceleration", task_every=7).health.tasks["ee_expert"]
    assert quiet.steps == 8  # steps 0, 7, ..., 49
    assert quiet.worst_error == pytest.approx(err[::7].max(), rel=1e-12)
    assert quiet.worst_condition == pytest.approx(data["cond/ee_expert"][::7].max(), rel=1e-12)
    import json
    json.dumps(out.health.as_dict(), allow_nan=False)


def test_an_unknown_violation_policy_or_task_period_is_refused(planar7):
    from wbc.errors import ConfigError

    with pytest.raises(ConfigError, match="on_violation"):
        run(controller(planar7), robots.KinematicPlant(planar7, dt=1e-2), q_start(planar7), None, 0.1,
            mode="acceleration", on_violation="ignore")
    with pytest.raises(ConfigError, match="task_every"):
        run(controller(planar7), robots.KinematicPlant(planar7, dt=1e-2), q_start(planar7), None, 0.1,
            mode="acceleration", task_every=0)


@pytest.mark.parametrize("duration", [-1, -0.1, float("nan"), float("inf"), -float("inf"), "1", True, None])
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


# ---------------------------------------------------------------- pybullet: what the plant really did

IIWA_Q0 = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0])


@pytest.fixture(scope="module")
def iiwa():
    return robots.load("kuka_iiwa")


def hold(robot, q0, kp=100.0, limits=None):
    """Hold the end effector where it is over a posture prior; no limits in the controller."""
    ee = ExpertPDTask(robot, "ee", target=robot.frame_position(q0, "ee"), kp=kp, cov=1e-4)
    return WholeBodyController(robot, PosturePrior(q0, kp=10.0, cov=1.0), [ee], "bayes", limits=limits)


class Pushed(robots.BulletPlant):
    """pybullet with a force (N, world x) on a link during a time window (s)."""

    def __init__(self, robot, force, window, link):
        super().__init__(robot)
        self.force, self.window, self.link = force, window, link

    def step_torque(self, u):
        if self.window[0] <= self.t < self.window[1]:
            w = self.world
            pb.applyExternalForce(w.body, w._link(self.link), [self.force, 0.0, 0.0], [0.0, 0.0, 0.0],
                                  pb.LINK_FRAME, physicsClientId=w.client)
        return super().step_torque(u)


def test_a_push_that_drives_a_joint_past_its_velocity_limit_fails_the_run_naming_joint_limit_and_time(iiwa):
    """80 N on the iiwa's last link for 0.1 s: a joint passes 10 rad/s.  Before the loop checked the
    limits this run ended ok=True."""
    log = Log()
    with Pushed(iiwa, 80.0, (0.1, 0.2), "lbr_iiwa_link_7") as plant:
        out = run(hold(iiwa, IIWA_Q0), plant, IIWA_Q0, None, 0.5, observers=[log])
    assert not out.ok
    speed = np.abs(out.qd)
    j = int(np.argmax(speed))
    assert speed[j] > 10.0 and 0.1 < out.t_end < 0.2  # it stopped at the first state beyond, during the push
    assert out.reason == (f"velocity limit broken at t = {out.t_end:.4f} s (state {out.steps}): {iiwa.joint_names[j]} "
                          f"|qd| = {speed[j]:.6g} rad/s against its velocity limit 10 rad/s "
                          f"(ratio {speed[j] / 10:.4g})")
    assert np.abs(log.states()[-2][4]).max() <= 10.0  # the state before was inside
    with Pushed(iiwa, 80.0, (0.1, 0.2), "lbr_iiwa_link_7") as plant:
        rec = run(hold(iiwa, IIWA_Q0), plant, IIWA_Q0, None, 0.5, on_violation="record")
    v = rec.health.checks["velocity"]
    assert rec.steps == 500 and v.worst_ratio > 2.0 and v.first_t == pytest.approx(out.t_end)
    assert rec.reason == out.reason


def test_with_clipping_the_recording_holds_the_applied_torque_beside_the_commanded_one(iiwa):
    """A reach 3 m away commands far more than 300 N·m; the clipping plant applies ±300: the torque check
    counts those steps *at* the limit, the saturation check how far the command was beyond it."""
    far = iiwa.frame_position(IIWA_Q0, "ee") + [3.0, 0.0, 0.0]
    ee = ExpertPDTask(iiwa, "ee", target=far, kp=100.0, cov=1e-4)
    ctrl = WholeBodyController(iiwa, PosturePrior(IIWA_Q0, kp=10.0, cov=1.0), [ee], "bayes", limits=None)
    rec = Recorder()
    with robots.BulletPlant(iiwa, clip_torques=True) as plant:
        out = run(ctrl, plant, IIWA_Q0, None, 0.05, rec, on_violation="record")
    data = rec.arrays()
    u, applied, tau = data["u"], data["u_applied"], iiwa.torque_limits
    np.testing.assert_array_equal(applied, np.clip(u, -tau, tau))
    saturated = (np.abs(u) > tau).any(axis=1)
    assert saturated.sum() > 10
    h = out.health.checks
    assert h["torque"].beyond == 0 and h["torque"].at_limit == saturated.sum() and h["torque"].worst_ratio == 1.0
    assert h["saturation"].beyond == saturated.sum() and not h["saturation"].safety
    assert h["saturation"].worst_ratio == pytest.approx((np.abs(u) / tau).max())
    assert h["saturation"].first_t == pytest.approx(data["t"][np.argmax(saturated)])
    assert "saturation" not in out.health.violations()
    with robots.BulletPlant(iiwa) as plant:  # no clipping: pybullet applies the command, the torque check breaks
        free = run(ctrl, plant, IIWA_Q0, None, 0.05)
    assert not free.ok and free.reason.startswith("torque limit broken at t = ")
    assert free.health.checks["saturation"].beyond == 0


def test_pybullets_silent_speed_cap_is_reported_when_no_limit_can_fire(tmp_path):
    """A robot without any limit, spun up by a stiff posture prior: pybullet caps the speed at 100 rad/s
    and the state stays finite.  Before, the run ended ok=True; now the cap is reported."""
    r = wheel(tmp_path, velocity=0)
    ctrl = WholeBodyController(r, PosturePrior(np.array([100.0]), kp=10.0, kd=0.0, cov=1.0), [], "bayes")
    with robots.BulletPlant(r) as plant:
        out = run(ctrl, plant, [0.0], None, 0.5)
    assert not out.ok and out.qd[0] == pytest.approx(100.0)
    assert out.reason.startswith(f"plant_velocity_cap reached at t = {out.t_end:.4f} s (state {out.steps}): spin ")
    assert out.health.checks["velocity"].samples == out.steps + 1 and out.health.checks["velocity"].worst_ratio == 0


def test_a_joint_held_on_its_stop_by_pybullet_is_at_the_limit_not_beyond(iiwa):
    """Started on joint 4's upper limit and pulled past it by the posture prior: pybullet's constraint holds
    it there (within the 1e-4 rad tolerance), every state counts *at* the limit, and the run is ok."""
    hi = iiwa.position_limits[1][3]
    q0 = IIWA_Q0.copy()
    q0[3] = hi
    beyond = q0 + np.r_[0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
    ctrl = WholeBodyController(iiwa, PosturePrior(beyond, kp=400.0, cov=1.0), [], "bayes", limits=None)
    with robots.BulletPlant(iiwa) as plant:
        out = run(ctrl, plant, q0, None, 0.5)
        assert abs(plant.q[3] - hi) < 1e-4
    pos = out.health.checks["position"]
    assert out.ok and pos.beyond == 0 and pos.at_limit == pos.samples == 501
    assert pos.worst_joint == "lbr_iiwa_joint_4" and pos.worst_ratio == pytest.approx(1.0, abs=1e-4 / hi)
