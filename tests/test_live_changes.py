"""Tasks that come and go: a controller changed between steps steps as a controller built with the new task list.

Each change (add at a priority, remove, replace, move, a new prior) is made in the middle of a closed-loop
run; the run must be, bit for bit, the run of a controller built with the old configuration up to the change
and a controller built with the new one after it, for the backends with different orderings (bayes,
qp, strict).  Bad changes are refused by name and leave the controller as it was; a step without changes
does not re-check anything.
"""

import numpy as np
import pytest

import robots
import wbc.controller as controller_module
from tasks import ExpertPDTask, FrameProMPTask, PosturePrior, PostureTask
from tasks.coordinates import FrameCoordinates
from tasks.expert import PDTask
from wbc.contacts import PointContact
from wbc.controller import WholeBodyController
from wbc.errors import ConfigError, UnknownNameError
from wbc.promp import ProMP

DT = 1e-3
Q0 = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.9, 0.0])


@pytest.fixture(scope="module")
def iiwa():
    return robots.load("kuka_iiwa")


@pytest.fixture(scope="module")
def promp(iiwa):
    x0 = iiwa.frame_position(Q0, "ee")
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 0.2, 41)
    demos = [x0 + np.outer(t / 0.2, 0.05 * rng.standard_normal(3)) for _ in range(8)]
    return ProMP.fit([t] * 8, demos, n_basis=6).controller(DT)  # a read-only gain table: tasks may share it


def make_tasks(iiwa, promp):
    """Fresh task objects by name (so that the reference controllers share nothing with the live one)."""
    x0 = iiwa.frame_position(Q0, "ee")
    return {
        "ee": ExpertPDTask(iiwa, "ee", x0 + [0.05, -0.03, 0.02], kp=60.0, cov=1e-3, name="ee"),
        "elbow": ExpertPDTask(iiwa, "lbr_iiwa_link_4", [0.0, 0.45], kp=30.0, cov=1e-2, coords="xz", name="elbow"),
        "wrist": PostureTask([0.2], kp=20.0, cov=1e-2, joints=[6], name="wrist"),
        "ee_promp": FrameProMPTask(iiwa, "ee", promp, name="ee_promp"),
    }


def closed_loop(iiwa, controllers, switch_at, n, change=None):
    """``n`` kinematic steps from Q0; ``controllers[0]`` before step ``switch_at`` and ``controllers[-1]``
    from it on, ``change(controllers[0])`` made just before that step.  Returns the q̈ and u of every step."""
    q, qd = Q0.copy(), np.zeros(iiwa.nv)
    out = []
    for k in range(n):
        if k == switch_at and change is not None:
            change(controllers[0])
        ctl = controllers[0] if k < switch_at else controllers[-1]
        s = ctl.step(q, qd, k * DT)
        out.append((s.qdd, s.u, [c.name for c in s.constraints]))
        q = q + DT * qd + 0.5 * DT * DT * s.qdd
        qd = qd + DT * s.qdd
    return out


CHANGES = {
    # name: (tasks before, tasks after, the change on the live controller given fresh task objects)
    "add_first": (["ee", "elbow"], ["wrist", "ee", "elbow"], lambda c, t: c.add_task(t["wrist"], 0)),
    "add_middle": (["ee", "elbow"], ["ee", "wrist", "elbow"], lambda c, t: c.add_task(t["wrist"], 1)),
    "add_last": (["ee"], ["ee", "elbow"], lambda c, t: c.add_task(t["elbow"])),
    "add_promp_first": (["elbow"], ["ee_promp", "elbow"], lambda c, t: c.add_task(t["ee_promp"], 0)),
    "remove_middle": (["ee", "wrist", "elbow"], ["ee", "elbow"], lambda c, t: c.remove_task("wrist")),
    "remove_first_by_object": (["ee", "elbow"], ["elbow"], lambda c, t: c.remove_task(c.tasks[0])),
    "replace": (["ee", "elbow"], ["ee", "wrist"], lambda c, t: c.replace_task("elbow", t["wrist"])),
    "move_up": (["ee", "wrist", "elbow"], ["elbow", "ee", "wrist"], lambda c, t: c.move_task("elbow", 0)),
}


@pytest.mark.parametrize("solver", ["bayes", "qp", "strict"])
@pytest.mark.parametrize("change", sorted(CHANGES))
def test_a_change_mid_run_steps_as_controllers_built_before_and_after_it(iiwa, promp, solver, change):
    before, after, do = CHANGES[change]
    tasks = make_tasks(iiwa, promp)
    live = WholeBodyController(iiwa, PosturePrior(Q0, kp=10.0, cov=1.0), [tasks[n] for n in before], solver, dt=DT)
    new = make_tasks(iiwa, promp)
    changed = closed_loop(iiwa, [live], 6, 12, lambda c: do(c, new))
    assert [t.name for t in live.tasks] == after
    a, b = make_tasks(iiwa, promp), make_tasks(iiwa, promp)
    ref = closed_loop(iiwa, [WholeBodyController(iiwa, PosturePrior(Q0, kp=10.0, cov=1.0), [a[n] for n in before],
                                                 solver, dt=DT),
                             WholeBodyController(iiwa, PosturePrior(Q0, kp=10.0, cov=1.0), [b[n] for n in after],
                                                 solver, dt=DT)], 6, 12)
    for (qdd, u, names), (qdd_r, u_r, names_r) in zip(changed, ref):
        assert names == names_r
        np.testing.assert_array_equal(qdd, qdd_r)
        np.testing.assert_array_equal(u, u_r)
    # and the change did change the run
    kept = closed_loop(iiwa, [WholeBodyController(iiwa, PosturePrior(Q0, kp=10.0, cov=1.0),
                                                  [make_tasks(iiwa, promp)[n] for n in before], solver, dt=DT)], 6, 12)
    assert not np.array_equal(kept[-1][0], changed[-1][0])


@pytest.mark.parametrize("solver", ["bayes", "qp", "strict"])
def test_a_new_prior_or_a_moved_target_mid_run_steps_as_a_controller_built_with_it(iiwa, promp, solver):
    tasks = make_tasks(iiwa, promp)
    live = WholeBodyController(iiwa, PosturePrior(Q0, kp=10.0), [tasks["ee"], tasks["wrist"]], solver, dt=DT)

    def change(c):
        c.set_prior(PosturePrior(Q0 + 0.2, kp=25.0, cov=0.5))
        c.task("wrist").set_target([-0.3], kp=35.0)

    changed = closed_loop(iiwa, [live], 5, 10, change)
    fresh = make_tasks(iiwa, promp)
    fresh["wrist"].set_target([-0.3], kp=35.0)
    ref = closed_loop(iiwa, [WholeBodyController(iiwa, PosturePrior(Q0, kp=10.0), [make_tasks(iiwa, promp)[n] for n in
                                                                                   ("ee", "wrist")], solver, dt=DT),
                             WholeBodyController(iiwa, PosturePrior(Q0 + 0.2, kp=25.0, cov=0.5),
                                                 [fresh["ee"], PostureTask([-0.3], kp=35.0, cov=1e-2, joints=[6],
                                                                           name="wrist")], solver, dt=DT)], 5, 10)
    for (qdd, u, _), (qdd_r, u_r, _) in zip(changed, ref):
        np.testing.assert_array_equal(qdd, qdd_r)
        np.testing.assert_array_equal(u, u_r)


def test_bad_changes_are_refused_by_name_and_leave_the_controller_as_it_was(iiwa, promp):
    tasks = make_tasks(iiwa, promp)
    hand = PointContact("ee", mu=0.5, name="hand", active=False)
    ctl = WholeBodyController(iiwa, PosturePrior(Q0), [tasks["ee"], tasks["elbow"]], contacts=[hand], dt=DT)
    names = [t.name for t in ctl.tasks]
    other = make_tasks(iiwa, promp)
    planar = robots.load("planar7")
    with pytest.raises(ConfigError, match="task names must be unique; repeated: ee"):
        ctl.add_task(other["ee"])
    with pytest.raises(ConfigError, match="contact names must differ from the task names; repeated: hand"):
        ctl.add_task(PostureTask([0.0], joints=[0], name="hand"))
    with pytest.raises(ConfigError, match="repeated: elbow"):
        ctl.replace_task("ee", other["elbow"])
    with pytest.raises(UnknownNameError, match="unknown task 'wrist'; valid: ee, elbow"):
        ctl.remove_task("wrist")
    with pytest.raises(UnknownNameError, match="unknown task 'ee'"):
        ctl.remove_task(other["ee"])  # the same name, but not this controller's task
    with pytest.raises(UnknownNameError, match="unknown task 'nope'"):
        ctl.task("nope")
    with pytest.raises(UnknownNameError, match="frame of task 'tip'.*'link_7'"):  # a planar arm's frame
        ctl.add_task(PDTask(FrameCoordinates(planar, "link_7"), [0.0, 0.0, 0.0], name="tip"))
    with pytest.raises(ConfigError, match="the new task must have a name and a constraint"):
        ctl.add_task(object())
    for bad in (3, -3, 1.0, True, "1"):
        with pytest.raises(ConfigError, match="index must be an integer priority position in -2..2"):
            ctl.add_task(other["wrist"], bad)
    with pytest.raises(ConfigError, match="priority position in -2..1"):
        ctl.move_task("ee", 2)
    with pytest.raises(ConfigError, match="prior must have a prior"):
        ctl.set_prior(tasks["ee"])
    assert [t.name for t in ctl.tasks] == names and ctl.tasks[0] is tasks["ee"]
    ctl.add_task(other["wrist"], -1)   # as list.insert: before the last
    assert [t.name for t in ctl.tasks] == ["ee", "wrist", "elbow"]
    assert ctl.remove_task("wrist") is other["wrist"] and ctl.task("elbow") is tasks["elbow"]


def test_a_step_without_changes_checks_nothing_again(iiwa, promp, monkeypatch):
    """The task checks run when a change is made, never in the step (the step reads one tuple)."""
    tasks = make_tasks(iiwa, promp)
    ctl = WholeBodyController(iiwa, PosturePrior(Q0), [tasks["ee"]], dt=DT)
    ctl.add_task(tasks["elbow"])
    calls = []
    monkeypatch.setattr(controller_module, "_check_task", lambda *a: calls.append(a))
    monkeypatch.setattr(type(tasks["ee"]), "check_robot", lambda self, robot: calls.append(self), raising=False)
    for k in range(3):
        ctl.step(Q0, np.zeros(iiwa.nv), k * DT)
    assert calls == []
    ctl.remove_task("elbow")
    assert calls == []  # removing checks the names only


def _ops():
    from hypothesis import strategies as st

    names = st.sampled_from(["ee", "elbow", "wrist", "ee_promp"])
    return st.lists(st.tuples(st.sampled_from(["add", "remove", "replace", "move"]), names, st.integers(-4, 4)),
                    min_size=1, max_size=8)


def test_any_sequence_of_changes_steps_as_a_controller_built_with_the_resulting_list(iiwa, promp):
    """Random sequences of add/remove/replace/move against a plain list as the model: the controller keeps
    the model's order (an invalid change is refused and changes nothing), and its step equals, bit for bit,
    the step of a controller built from scratch with the resulting list."""
    from hypothesis import given, settings

    q, qd = Q0 + 0.1, np.linspace(-0.5, 0.5, 7)

    @settings(max_examples=40, deadline=None)
    @given(_ops())
    def check(ops):
        live = WholeBodyController(iiwa, PosturePrior(Q0), [], "bayes", dt=DT)
        pool, model = make_tasks(iiwa, promp), []
        for op, name, index in ops:
            try:
                if op == "add":
                    live.add_task(pool[name], index)
                elif op == "remove":
                    live.remove_task(name)
                elif op == "replace":
                    live.replace_task(model[index % len(model)] if model else name, pool[name])
                else:
                    live.move_task(name, index)
            except (ConfigError, UnknownNameError):
                ok = False
            else:
                ok = True
            expect, n = list(model), len(model)
            if op == "add":
                valid = name not in model and -n <= index <= n
                if valid:
                    expect.insert(index, name)
            elif op == "remove":
                valid = name in model
                if valid:
                    expect.remove(name)
            elif op == "replace":
                valid = n > 0 and (name not in model or model[index % n] == name)
                if valid:
                    expect[index % n] = name
            else:
                valid = name in model and -n <= index < n
                if valid:
                    expect.insert(index % n, expect.pop(expect.index(name)))
            assert ok == valid, (op, name, index, model)
            model = expect
            assert [t.name for t in live.tasks] == model
        fresh = WholeBodyController(iiwa, PosturePrior(Q0), [make_tasks(iiwa, promp)[n] for n in model], "bayes",
                                    dt=DT)
        a, b = live.step(q, qd, 0.05), fresh.step(q, qd, 0.05)
        np.testing.assert_array_equal(a.qdd, b.qdd)
        np.testing.assert_array_equal(a.u, b.u)

    check()
