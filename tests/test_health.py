"""``wbc.health``: the loop's checks against a literal, joint-by-joint reference; at the limit vs beyond; bad input."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from wbc.errors import ConfigError, InputError
from wbc.health import SAFETY_CHECKS, HealthMonitor, Tolerances

INF = math.inf


def toy(nv=6, free_base=False):
    """Mixed limits: two-sided, unlimited, one bound only, and lo = hi (a locked joint)."""
    lo = np.array([-1.0, -INF, -2.0, 0.5, -INF, -0.3])[:nv]
    hi = np.array([1.0, INF, INF, 0.5, 3.0, 0.7])[:nv]
    vel = np.array([2.0, INF, 5.0, 1.0, 3.0, 4.0])[:nv]
    eff = np.array([10.0, 20.0, INF, 5.0, 7.0, 1.0])[:nv]
    names = tuple(f"j{i}" for i in range(nv))
    if free_base:
        lo, hi = np.r_[[-INF] * 6, lo], np.r_[[INF] * 6, hi]
        vel, eff = np.r_[[INF] * 6, vel], np.r_[[INF] * 6, eff]
        names = tuple(f"base_{i}" for i in range(6)) + names
    n = len(names)
    return SimpleNamespace(nv=n, nq=n + (1 if free_base else 0), joint_names=names, position_limits=(lo, hi),
                           velocity_limits=vel, torque_limits=eff)


def reference(robot, cap, samples, tol, torque_mode):
    """Every check by its definition (wbc/health.py), one joint at a time."""
    lo, hi = robot.position_limits
    vel, eff = robot.velocity_limits, robot.torque_limits
    off = robot.nq - robot.nv
    out = {c: dict(samples=0, beyond=0, at_limit=0, worst=0.0, first=None) for c in (*SAFETY_CHECKS, "saturation")}

    def ratios(check, q, qd, u, uc):
        r, eps = [], []
        for i in range(robot.nv):
            if check == "position":
                x = q[i + off]
                if math.isfinite(lo[i]) and math.isfinite(hi[i]) and hi[i] > lo[i]:
                    h = (hi[i] - lo[i]) / 2
                    r.append(abs(x - (hi[i] + lo[i]) / 2) / h)
                    eps.append(tol.position / h)
                elif math.isfinite(lo[i]) or math.isfinite(hi[i]):
                    r.append(1 + max(lo[i] - x, x - hi[i]))
                    eps.append(tol.position)
                else:
                    r.append(0.0)
                    eps.append(0.0)
            else:
                lim = {"velocity": vel, "torque": eff, "plant_velocity_cap": cap}[check][i]
                val = {"velocity": qd, "torque": u, "plant_velocity_cap": qd}[check][i]
                r.append(abs(val) / lim if math.isfinite(lim) else 0.0)
                eps.append(tol.relative)
        return r, eps

    for k, (q, qd, u, uc) in enumerate(samples):
        for c in out:
            if c in ("torque", "saturation") and u is None:
                continue
            if c == "saturation" and not torque_mode:
                continue
            o = out[c]
            o["samples"] += 1
            if c == "saturation":
                s = [eff[i] if math.isfinite(eff[i]) else 1.0 for i in range(robot.nv)]
                hit = [abs(uc[i] - u[i]) / s[i] > tol.relative for i in range(robot.nv)]
                if any(hit):
                    o["beyond"] += 1
                    o["worst"] = max(o["worst"], max(abs(uc[i]) / s[i] for i in range(robot.nv) if hit[i]))
                    o["first"] = o["first"] if o["first"] is not None else k
                continue
            r, eps = ratios(c, q, qd, u, uc)
            o["worst"] = max(o["worst"], max(r))
            if c == "plant_velocity_cap":
                beyond = any(x >= 1 - tol.relative for x in r)
                at = False
            else:
                beyond = any(x > 1 + e for x, e in zip(r, eps))
                at = any(x >= 1 - e for x, e in zip(r, eps))
            if beyond:
                o["beyond"] += 1
                o["first"] = o["first"] if o["first"] is not None else k
            elif at:
                o["at_limit"] += 1
    return out


def near_limits(rng, robot, cap, n):
    """Samples whose entries sit inside, at (within the tolerances) or just beyond the limits."""
    lo, hi = robot.position_limits
    vel, eff = robot.velocity_limits, robot.torque_limits
    off = robot.nq - robot.nv
    wiggle = np.array([0.0, 0.5e-4, -0.5e-4, 2e-4, -2e-4, 0.3, -0.3])
    rel = np.array([0.0, 0.5e-6, -0.5e-6, 2e-6, -2e-6, 0.2, -0.2])

    out = []
    for k in range(n):
        side = rng.random(robot.nv) < 0.5
        q = np.where(side, np.where(np.isfinite(hi), hi, 1.0), np.where(np.isfinite(lo), lo, -1.0))
        q = q + rng.choice(wiggle, size=robot.nv)
        q = np.r_[np.zeros(off), q]
        sign = rng.choice([-1.0, 1.0], size=robot.nv)
        qd = sign * np.where(np.isfinite(vel), vel * (1 + rng.choice(rel, size=robot.nv)), rng.uniform(0, 50, robot.nv))
        if rng.random() < 0.2:
            qd = qd * 0.1
        if rng.random() < 0.1:
            qd = np.full(robot.nv, cap[0]) * (1 + rng.choice(rel, size=robot.nv))
        u = sign * np.where(np.isfinite(eff), eff * (1 + rng.choice(rel, size=robot.nv)), rng.uniform(0, 9, robot.nv))
        uc = u + rng.choice([0.0, 0.0, 0.0, 1e-8, 3.0], size=robot.nv) * (rng.random() < 0.5)
        out.append((q, qd, None, None) if k == 0 else (q, qd, u, uc))
    return out


@pytest.mark.parametrize("free_base", [False, True])
@pytest.mark.parametrize("torque_mode", [True, False])
def test_counts_worst_ratios_and_first_violations_equal_a_literal_reference(free_base, torque_mode):
    rng = np.random.default_rng(7)
    robot = toy(free_base=free_base)
    cap = np.full(robot.nv, 40.0)
    tol = Tolerances()
    samples = near_limits(rng, robot, cap, 400)
    mon = HealthMonitor(robot, cap, torque_mode, "record", tol)
    for k, (q, qd, u, uc) in enumerate(samples):
        mon.check(k, 0.01 * k, q, qd, uc, u, 0.01 * (k - 1))
    ref = reference(robot, cap, samples, tol, torque_mode)
    for c, o in ref.items():
        rec = mon.record.checks[c]
        assert (rec.samples, rec.beyond, rec.at_limit) == (o["samples"], o["beyond"], o["at_limit"]), c
        assert rec.worst_ratio == pytest.approx(o["worst"], rel=1e-12, abs=1e-300), c
        if o["first"] is None:
            assert rec.first_t is None
        else:
            state = c not in ("torque", "saturation")
            assert rec.first_t == pytest.approx(0.01 * o["first"] - (0 if state else 0.01)), c
    assert all(ref[c]["beyond"] > 0 and ref[c]["at_limit"] > 0 for c in ("position", "velocity", "torque"))
    assert ref["plant_velocity_cap"]["beyond"] > 0 and (ref["saturation"]["beyond"] > 0) == torque_mode
    json.dumps(mon.record.as_dict(), allow_nan=False)


def test_a_joint_resting_on_its_stop_is_at_the_limit_one_pushed_past_the_tolerance_is_beyond():
    robot = toy()
    mon = HealthMonitor(robot, np.full(6, INF), True)
    q = np.array([0.0, 0.0, 0.0, 0.5, 0.0, 0.0])
    z = np.zeros(6)
    for dq in (0.0, 0.9e-4, -0.9e-4):
        assert mon.check(1, 0.1, q + [dq + 1.0, 0, 0, 0, 0, 0], z, z, z, 0.0) is None
    pos = mon.record.checks["position"]
    assert (pos.at_limit, pos.beyond) == (3, 0)
    v = mon.check(2, 0.2, q + [1.0 + 1.1e-4, 0, 0, 0, 0, 0], z, z, z, 0.1)
    assert (v.check, v.joint, v.value, v.limit, v.where) == ("position", "j0", 1.0 + 1.1e-4, 1.0, "state 2")
    assert mon.record.reason.startswith("position limit broken at t = 0.2000 s (state 2): j0 q = 1.00011 against")
    # speeds and torques: at the limit up to 1e-6 of it
    qd = np.array([2.0 * (1 + 0.9e-6), 0, 0, 0, 0, 0])
    assert mon.check(3, 0.3, q, qd, z, z, 0.2) is None and mon.record.checks["velocity"].at_limit == 1
    u = np.array([0, 0, 0, 0, 0, -1.0 * (1 + 1.1e-6)])
    v = mon.check(4, 0.4, q, z, u, u, 0.3)
    assert (v.check, v.joint, v.where, v.t) == ("torque", "j5", "step 3", 0.3)
    assert mon.record.checks["saturation"].beyond == 0  # applied as commanded


def test_the_locked_and_one_sided_joints_are_measured_in_rad_past_their_bound():
    robot = toy()
    mon = HealthMonitor(robot, np.full(6, INF), False, "record")
    z = np.zeros(6)
    q = np.array([0.0, 0.0, -1.5, 0.5, 0.0, 0.0])  # j2 0.5 rad inside its one bound, j3 on its lo = hi
    assert mon.check(0, 0.0, q, z) is None
    pos = mon.record.checks["position"]
    assert (pos.at_limit, pos.beyond, pos.worst_ratio, pos.worst_joint) == (1, 0, 1.0, "j3")
    q = np.array([0.0, 0.0, -2.5, 0.75, 0.0, 0.0])  # j2 0.5 rad past its bound, j3 0.25 rad
    v = mon.check(1, 0.1, q, z)
    assert (v.joint, v.ratio, v.value, v.limit) == ("j2", 1.5, -2.5, -2.0)
    pos = mon.record.checks["position"]
    assert (pos.beyond, pos.worst_ratio, pos.worst_joint, pos.first_joint) == (1, 1.5, "j2", "j2")


@pytest.mark.parametrize("field, value, message", [
    ("velocity_limits", np.array([2.0, 0.0, 5.0, 1.0, 3.0, 4.0]), "velocity limits must be > 0.*j1 = 0.0"),
    ("torque_limits", np.array([10.0, 20.0, np.nan, 5.0, 7.0, -1.0]), "torque limits must be > 0.*j2 = nan, j5 = -1.0"),
    ("position_limits", (np.full(6, 1.0), np.zeros(6)), "lower <= upper"),
    ("position_limits", (np.zeros(5), np.zeros(5)), r"each \(6,\)"),
])
def test_limits_that_cannot_be_checked_are_refused_naming_the_joint(field, value, message):
    robot = toy()
    setattr(robot, field, value)
    with pytest.raises(InputError, match=message):
        HealthMonitor(robot, np.full(6, INF), True)


def test_a_bad_policy_tolerance_or_cap_is_refused():
    robot = toy()
    with pytest.raises(ConfigError, match="on_violation"):
        HealthMonitor(robot, INF, True, policy="warn")
    with pytest.raises(InputError, match="tolerance 'position'"):
        Tolerances(position=-1.0)
    with pytest.raises(InputError, match="relative"):
        Tolerances(relative=float("nan"))
    with pytest.raises(InputError, match="plant's velocity cap"):
        HealthMonitor(robot, 0.0, True)
