"""The compiled joint limits (``wbc._limits``) against their numpy reference, bit for bit.

:meth:`wbc.joint_limits.JointLimits.limits` and :meth:`wbc.problem.Limits.satisfied_by` take the C
kernel when it is built; it does the numpy code's element-wise operations in the same order, so the
bounds, the torque rows and every feasibility verdict must be identical — the bytes, not a tolerance —
on random states of a fixed-base arm, the iCub and the floating-base iCub, at and beyond the limits,
with every option combination (position, velocity, acceleration, torque on and off).
"""

import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robots
from wbc import kernels
from wbc.joint_limits import JointLimits
from wbc.problem import Limits

needs_kernel = pytest.mark.skipif(kernels.LIMITS is None,
                                  reason="wbc._limits is not in use here (not built, or WBC_KERNEL=numpy)")

ROBOTS = {name: robots.load(name) for name in ("kuka_iiwa", "icub")}
ROBOTS["icub_floating"] = robots.load("icub", floating_base=True)


def test_the_limits_kernel_is_built_where_ci_requires_it() -> None:
    # .ci/run sets WBC_REQUIRE_COMPILED: a build that fell back to numpy must fail there
    if os.environ.get("WBC_REQUIRE_COMPILED"):
        assert kernels.LIMITS is not None, "wbc._limits did not build or import"


def test_wbc_kernel_numpy_turns_the_kernels_off(monkeypatch) -> None:
    monkeypatch.setenv("WBC_KERNEL", "numpy")
    assert kernels.load("_limits") is None and kernels.load("_cascade") is None


def _state(robot, rng: np.random.Generator, spread: float, speed: float) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = robot.position_limits  # (nv,): a free base's 6 entries unlimited
    q = robot.neutral()
    j = 0 if robot.fixed_base else 7  # the joints in q; a free base's 7 coordinates before them
    lo, hi = lo[robot.nv - (robot.nq - j):], hi[robot.nv - (robot.nq - j):]
    q[j:] = np.clip(q[j:] + spread * rng.standard_normal(robot.nq - j), lo, hi)
    if not robot.fixed_base:
        q[:3] = rng.standard_normal(3)
    return q, speed * rng.standard_normal(robot.nv)


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@needs_kernel
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), name=st.sampled_from(sorted(ROBOTS)),
       position=st.booleans(), velocity=st.booleans(), torque=st.booleans(),
       acc=st.sampled_from([None, 5.0, 400.0, "vector"]), spread=st.sampled_from([0.0, 0.3, 3.0]),
       speed=st.sampled_from([0.0, 0.5, 50.0]), dt=st.sampled_from([1e-3, 4e-3]))
def test_the_compiled_limits_are_numpys_bit_for_bit(seed, name, position, velocity, torque, acc, spread, speed,
                                                     dt) -> None:
    robot = ROBOTS[name]
    rng = np.random.default_rng(seed)
    if acc == "vector":
        acc = rng.uniform(1.0, 100.0, robot.nv)
    jl = JointLimits(dt=dt, position=position, velocity=velocity, torque=torque, acceleration=acc)
    for _ in range(5):
        q, qd = _state(robot, rng, spread, speed)
        c, p = jl.limits(robot, q, qd), jl.limits_numpy(robot, q, qd)
        for field in ("lb", "ub", "G", "h"):
            assert _same(getattr(c, field), getattr(p, field)), field
        assert c.n == p.n == robot.nv
        # verdicts on points inside, on, and outside the bounds (a QP's answer sits on them)
        lb, ub = p.lb, p.ub
        both = np.isfinite(lb) & np.isfinite(ub)
        mid = np.where(np.isfinite(lb), lb, np.where(np.isfinite(ub), ub, 0.0))
        mid[both] = 0.5 * (lb[both] + ub[both])
        for x in (mid, np.where(np.isfinite(lb), lb, mid), np.where(np.isfinite(ub), ub, mid),
                  mid + 1e3 * rng.standard_normal(robot.nv), np.nextafter(np.where(np.isfinite(ub), ub, mid), np.inf)):
            assert c.satisfied_by(x) == p.satisfied_by_numpy(x)
            assert c.satisfied_by(x, 1e-6) == p.satisfied_by_numpy(x, 1e-6)


@needs_kernel
@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 9), m=st.integers(0, 6),
       parts=st.tuples(st.booleans(), st.booleans(), st.booleans()), nan=st.sampled_from([None, "x", "lb", "h"]))
def test_the_compiled_feasibility_test_is_numpys(seed, n, m, parts, nan) -> None:
    """Random limits and points, infinite bounds, an empty ``G``, NaN entries: the same verdict."""
    rng = np.random.default_rng(seed)
    has_lb, has_ub, has_g = parts
    lb = rng.uniform(-2, 0, n) if has_lb else None
    ub = rng.uniform(0, 2, n) if has_ub else None
    if lb is not None and n:
        lb[rng.random(n) < 0.3] = -np.inf
    G = rng.standard_normal((m, n)) if has_g else None
    h = rng.uniform(0, 1, m) if has_g else None
    x = rng.uniform(-2.5, 2.5, n)
    if nan == "x" and n:
        x[rng.integers(n)] = np.nan
    if nan == "lb" and lb is not None and n:
        lb[rng.integers(n)] = np.nan
    if nan == "h" and h is not None and m:
        h[rng.integers(m)] = np.nan
    lim = Limits(lb, ub, G, h, n)
    for rtol in (1e-12, 0.3):
        assert lim.satisfied_by(x, rtol) == lim.satisfied_by_numpy(x, rtol)


@needs_kernel
def test_the_kernel_names_a_bad_array() -> None:
    k = kernels.LIMITS
    z = np.zeros(3)
    with pytest.raises(ValueError, match="lb"):
        k.bounds(z, z, 1e-3, z, z, None, None, 0.0, None, np.zeros(2), z.copy())
    with pytest.raises(TypeError, match="q must be a 1-D float64"):
        k.bounds(np.zeros(3, dtype=int), z, 1e-3, None, None, None, None, 0.0, None, z.copy(), z.copy())
    with pytest.raises(ValueError, match="pairs"):
        k.bounds(z, z, 1e-3, z, None, None, None, 0.0, None, z.copy(), z.copy())
    with pytest.raises(ValueError, match="C-contiguous"):
        k.torque_rows(np.eye(3), z, z, np.zeros((6, 3), order="F"), np.zeros(6))
    with pytest.raises(ValueError, match="x"):
        k.satisfied(z, np.zeros(4), None, None, None, 1e-12)


def test_limits_of_an_integer_state_take_the_numpy_path() -> None:
    robot = ROBOTS["kuka_iiwa"]
    jl = JointLimits(dt=1e-3, torque=False)
    q, qd = np.zeros(robot.nv, dtype=int), np.ones(robot.nv, dtype=int)
    a, b = jl.limits(robot, q, qd), jl.limits_numpy(robot, q.astype(float), qd.astype(float))
    assert all(_same(getattr(a, f), getattr(b, f)) for f in ("lb", "ub", "G", "h"))


def _vec(rng: np.random.Generator, n: int, infs: bool, nan: bool) -> np.ndarray:
    v = rng.standard_normal(n) * 10.0 ** rng.integers(-3, 4)
    if infs and n:
        v[rng.random(n) < 0.3] = np.inf * rng.choice([-1, 1])
    if nan and n:
        v[rng.integers(n)] = np.nan
    return v


@needs_kernel
@settings(max_examples=120, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 8), mc=st.integers(0, 5), me=st.integers(0, 3),
       parts=st.tuples(st.booleans(), st.booleans(), st.booleans(), st.booleans(), st.booleans()),
       nan=st.booleans())
def test_the_compiled_qp_checks_are_numpys(seed, n, mc, me, parts, nan) -> None:
    """``QPData.violation`` and ``active_count`` (C after numpy's products) against their numpy
    references on random data with infinite bounds and NaN entries: the same float, the same count."""
    from wbc.solvers.optimality import active_count, active_count_numpy
    from wbc.solvers.qp_backends import QPData

    rng = np.random.default_rng(seed)
    has_c, has_lo, has_e, has_lb, has_ub = parts
    x = _vec(rng, n, False, nan and rng.random() < 0.5)
    d = QPData(np.eye(n), np.zeros(n),
               rng.standard_normal((me, n)) if has_e else None, _vec(rng, me, False, nan) if has_e else None,
               rng.standard_normal((mc, n)) if has_c else None, _vec(rng, mc, True, False) if has_c and has_lo else None,
               _vec(rng, mc, True, nan) if has_c else None, _vec(rng, n, True, False) if has_lb else None,
               _vec(rng, n, True, nan) if has_ub else None)
    a, b = d.violation(x), d.violation_numpy(x)
    assert a == b or (a != a and b != b)
    lim = Limits(d.lb, d.ub, d.C, d.hi if d.C is not None else None, n)
    for rtol in (1e-7, 0.5):
        assert active_count(lim, x, rtol) == active_count_numpy(lim, x, rtol)


@needs_kernel
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 8), r=st.integers(0, 8), mg=st.integers(0, 4),
       parts=st.tuples(st.booleans(), st.booleans()), known=st.booleans(), relax=st.sampled_from([0.0, 1e-9]))
def test_the_compiled_limit_rows_are_numpys(seed, n, r, mg, parts, known, relax, monkeypatch) -> None:
    """``limits_qp`` with a basis ``N`` (the limited cascade's covariance root, hqp's null space): the rows
    filled in C equal numpy's concatenation, the bytes of every array."""
    from wbc.solvers import qp_backends

    rng = np.random.default_rng(seed)
    has_lb, has_ub = parts
    if not (has_lb or has_ub):
        has_lb = True
    lb = _vec(rng, n, True, False) if has_lb else None
    ub = _vec(rng, n, True, False) if has_ub else None
    G = rng.standard_normal((mg, n)) if mg else None
    lim = Limits(lb, ub, G, rng.standard_normal(mg) if mg else None, n)
    x0, N = rng.standard_normal(n), np.asfortranarray(rng.standard_normal((n, r)))
    a = qp_backends.limits_qp(np.eye(r), np.zeros(r), x0, N, lim, known, relax)
    with monkeypatch.context() as m:
        m.setattr(qp_backends, "LIMITS", None)
        b = qp_backends.limits_qp(np.eye(r), np.zeros(r), x0, N, lim, known, relax)
    for field in ("C", "lo", "hi", "lb", "ub", "E", "e"):
        assert _same(getattr(a, field), getattr(b, field)), field


@needs_kernel
def test_the_kernels_maximum_and_minimum_are_numpys_for_nan_and_signed_zeros() -> None:
    """``bounds``' max/min against ``np.maximum``/``np.minimum`` on ±0, NaN and ±inf (review: ``a >= b ? a : b``
    gave −0 where numpy gives +0, and dropped a NaN).  numpy's sign of a tied zero is its x86-64 loops'
    (its SIMD paths elsewhere may differ): the test asserts this machine's numpy."""
    k = kernels.LIMITS
    vals = np.array([0.0, -0.0, 1.0, -1.0, np.inf, -np.inf, np.nan])
    a, b = np.meshgrid(vals, vals)
    a, b = a.ravel(), b.ravel()
    n = a.shape[0]
    zero = np.zeros(n)
    # velocity off, the acceleration bound and the position damper: lb = min(max(-acc, loc - s), acc)
    for acc_scale in (1.0, 2.0):
        acc = np.abs(b) * acc_scale + 1.0
        lb, ub = np.empty(n), np.empty(n)
        k.bounds(zero, zero, 1.0, None, None, a, a, 1.0, acc, lb, ub)
        plb = np.minimum(np.maximum(-acc, a - (zero * 1.0 + zero / 1.0)), acc)
        pub = np.maximum(np.minimum(acc.copy(), a - (zero * 1.0 + zero / 1.0)), -acc)
        assert lb.tobytes() == plb.tobytes() and ub.tobytes() == np.maximum(pub, plb).tobytes()
    lb, ub = np.empty(n), np.empty(n)
    k.bounds(zero, zero, 1.0, a, b, None, None, 0.0, None, lb, ub)  # vlo − q̇/dt with q̇ = 0: a − 0
    assert lb.tobytes() == (a - zero / 1.0).tobytes() and ub.tobytes() == (b - zero / 1.0).tobytes()
    lb, ub = np.empty(n), np.empty(n)
    k.bounds(zero, zero, 1.0, a, b, a, b, 1.0, None, lb, ub)
    s = zero * 1.0 + zero / 1.0
    l0, u0 = a - zero / 1.0, b - zero / 1.0
    plb = np.minimum(np.maximum(l0, a - s), u0)
    pub = np.maximum(np.minimum(u0, b - s), l0)
    assert lb.tobytes() == plb.tobytes() and ub.tobytes() == np.maximum(pub, plb).tobytes()


def test_limits_built_from_lists_scalars_and_other_dtypes_keep_numpys_answer() -> None:
    """Review: the kernel path raised where numpy answered (limits built directly from lists or scalars,
    an integer, float32 or big-endian point): those go numpy's way, with numpy's verdict."""
    from wbc.solvers.optimality import active_count, active_count_numpy
    from wbc.solvers.qp_backends import QPData

    x = np.array([0.5, -2.0])
    for lim in (Limits(lb=[-1.0, -1.0], ub=[1.0, 1.0]), Limits(lb=-1.0, ub=1.0),
                Limits(lb=np.array([-1, -1]), ub=np.array([1, 1]), G=[[1.0, 0.0]], h=[0.2])):
        assert lim.satisfied_by(x) == lim.satisfied_by_numpy(x) is False
        assert active_count(lim, x, 0.5) == active_count_numpy(lim, x, 0.5)
    lim = Limits(np.full(3, -1.0), np.full(3, 1.0), None, None, 3)
    for y in (np.zeros(3, dtype=int), np.zeros(3, dtype=np.float32), np.zeros(3, dtype=">f8")):
        assert lim.satisfied_by(y) and lim.satisfied_by_numpy(y)
    d = QPData(np.eye(2), np.zeros(2), lb=np.float64(-1.0), ub=np.float64(1.0))
    assert d.violation(x) == d.violation_numpy(x)


def test_the_plans_row_selectors_gather_the_rows_they_select() -> None:
    """A ``FramePDLaw``'s rows (a slice or an index array of x, y, z) become the kernel's row indices
    through ``np.arange(3)[rows]``: out of order and sliced, the kernel gathers what numpy's indexing does."""
    from wbc.plan import FramePDLaw, build_plan

    robot = ROBOTS["kuka_iiwa"]

    class Rows:
        revision = None

        def __init__(self, name, rows):
            self.name, self.rows = name, rows

        def plan_law(self):
            d = len(np.arange(3)[self.rows])
            z = np.zeros(d)
            return FramePDLaw("ee", self.rows, np.full(d, 10.0), np.full(d, 2.0), z, z, z, np.eye(d) * 1e-3)

    class Prior:
        name, revision = "prior", None

        def plan_law(self):
            return None

        def prior(self, robot, q, qd, t):
            from wbc import Gaussian
            return Gaussian(np.zeros(robot.nv), np.eye(robot.nv))

    plan = build_plan(robot, Prior(), [Rows("zx", np.array([2, 0])), Rows("yz", slice(1, 3))])
    assert plan._spec == ((0, (2, 0), 0), (0, (1, 2), 2))
    q, qd = robot.neutral() + 0.2, np.full(robot.nv, 0.1)
    a = plan.terms(q, qd, 0.0)
    x = plan._X.copy()
    plan._kernel = None
    b = plan.terms(q, qd, 0.0)
    p = robot.frame_position(q, "ee")
    assert np.array_equal(x, p[[2, 0, 1, 2]]) and np.array_equal(plan._X, x)
    for c, d in zip(a[1], b[1], strict=True):
        assert c.b.tobytes() == d.b.tobytes() and np.array_equal(c.A, d.A)
