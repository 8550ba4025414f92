"""A ProMP over orientations, learned in the tangent space at the demonstrations' mean orientation
(tasks.FrameRotationVectorCoordinates), reproduces the demonstrated distribution of orientations in
closed loop on the iiwa (Monte Carlo)."""

import numpy as np

import robots
from tasks import FrameRotationVectorCoordinates, ProMPTask
from wbc import so3
from wbc.linalg import psd_sqrt
from wbc.promp import ProMP

Q_NOMINAL = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])
DURATION, N_DEMOS, N_SAMPLES = 1.0, 40, 51


def demonstrations(robot, rng):
    """``R_i(t) = exp(φ_i(t)) R_n``: from a start drawn around the nominal hand orientation ``R_n`` (σ 0.05 rad)
    to a goal drawn around a turn of 0.6 rad (σ 0.1 rad), along a minimum-jerk profile.  ``R_n`` is 2.6 rad
    from the identity and the turn is mostly about ``R_n``'s own axis, so the movement passes the half turn
    from the identity (a chart at the identity wraps there)."""
    Rn = robot.frame_rotation(Q_NOMINAL, "ee")
    t = np.linspace(0.0, DURATION, N_SAMPLES)
    s = t / DURATION
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    n = so3.log(Rn) / np.linalg.norm(so3.log(Rn))
    goal = 0.55 * n + 0.25 * np.cross(n, [0.0, 0.0, 1.0])
    demos = []
    for _ in range(N_DEMOS):
        a, b = 0.05 * rng.standard_normal(3), goal + 0.1 * rng.standard_normal(3)
        demos.append([so3.exp(a + (b - a) * si) @ Rn for si in s])
    return t, np.asarray(demos)  # (N_DEMOS, N_SAMPLES, 3, 3)


def geodesic_stats(Rs):
    """Karcher mean and RMS geodesic distance to it."""
    Rm = so3.karcher_mean(Rs)
    return Rm, float(np.sqrt(np.mean([np.sum(so3.log(R @ Rm.T) ** 2) for R in Rs])))


def test_the_chart_at_the_mean_holds_the_demonstrations_where_one_at_the_identity_wraps():
    """Why the tangent space at the mean: 2.9 rad from the identity, the identity chart ``log(R)`` jumps by
    ~2π where a demonstration crosses |φ| = π; at the Karcher mean every demonstration is within 0.8 rad."""
    robot = robots.load("kuka_iiwa")
    t, demos = demonstrations(robot, np.random.default_rng(0))
    at_mean = FrameRotationVectorCoordinates(robot, "ee", so3.karcher_mean(demos[:, ::5].reshape(-1, 3, 3)))
    at_identity = FrameRotationVectorCoordinates(robot, "ee")
    phi_mean = np.array([[at_mean.to_vector(R) for R in d] for d in demos])
    phi_id = np.array([[at_identity.to_vector(R) for R in d] for d in demos])
    assert np.linalg.norm(phi_mean, axis=-1).max() < 0.8
    steps_mean = np.linalg.norm(np.diff(phi_mean, axis=1), axis=-1).max()
    steps_id = np.linalg.norm(np.diff(phi_id, axis=1), axis=-1).max()
    assert steps_mean < 0.05 < 5.0 < steps_id  # smooth at the mean; a jump of ~2π somewhere at the identity


def reproduce(seed=1, n_rollouts=120, dt=0.02, noise=True):
    """Demonstrations, the ProMP over their rotation vectors at the Karcher mean, and ``n_rollouts`` closed
    loops on the iiwa through :class:`ProMPTask` (``noise``: draw ``ẍ`` from the policy, else take its mean);
    per checked time ``t``: the demonstrated and reproduced Karcher means and RMS geodesic spreads, and the
    chart covariances (reproduced, the ProMP's)."""
    robot = robots.load("kuka_iiwa")
    rng = np.random.default_rng(seed)
    t, demos = demonstrations(robot, rng)
    coords = FrameRotationVectorCoordinates(robot, "ee", so3.karcher_mean(demos.reshape(-1, 3, 3)))
    phis = [np.array([coords.to_vector(R) for R in d]) for d in demos]
    promp = ProMP.fit([t] * N_DEMOS, phis, n_basis=8)
    task = ProMPTask(coords, promp.controller(dt), name="orientation")
    n_steps = int(round(DURATION / dt))
    check = {0: 0.0, n_steps // 2: 0.5, n_steps: 1.0}
    out: dict = {k: [] for k in check}
    phi_out: dict = {k: [] for k in check}
    m0, L0 = promp.mean(0.0), psd_sqrt(promp.cov(0.0))
    pinv = lambda J, v: J.T @ np.linalg.solve(J @ J.T, v)  # J is 3 × 7 and full rank here
    roots: dict = {}
    for _ in range(n_rollouts):
        y0 = m0 + L0 @ rng.standard_normal(6)
        q = Q_NOMINAL.copy()
        for _ in range(6):  # IK: φ(q) = φ0
            x, J, _ = coords.terms(robot, q, np.zeros(7))
            q = q + pinv(J, y0[:3] - x)
        qd = pinv(coords.terms(robot, q, np.zeros(7))[1], y0[3:])
        for k in range(n_steps + 1):
            if k in check:
                out[k].append(robot.frame_rotation(q, "ee"))
                phi_out[k].append(coords.position(robot, q))
            if k == n_steps:
                break
            c = task.constraint(robot, q, qd, k * dt)   # A = J, b = μ_ẍ − J̇ q̇, Σ = Σ_u (Eq. 5)
            if k not in roots:
                roots[k] = psd_sqrt(c.cov)
            qdd = pinv(c.A, c.b + (roots[k] @ rng.standard_normal(3) if noise else 0.0))
            q, qd = q + dt * qd + 0.5 * dt * dt * qdd, qd + dt * qdd
    stats = {}
    for k, tk in check.items():
        i = int(round(tk / (t[1] - t[0])))
        demo_mean, demo_spread = geodesic_stats(demos[:, i])
        rep_mean, rep_spread = geodesic_stats(out[k])
        stats[tk] = {"mean_gap": float(np.linalg.norm(so3.log(rep_mean @ demo_mean.T))),
                     "demo_spread": demo_spread, "spread_ratio": rep_spread / demo_spread,
                     "C_rep": np.cov(np.array(phi_out[k]).T), "C_promp": promp.cov(tk)[:3, :3]}
    return stats


def test_an_orientation_promp_reproduces_the_demonstrated_orientations_in_closed_loop():
    """Fit a ProMP over ``φ = log(R R̄ᵀ)``, R̄ the Karcher mean of the demonstrations; run it through
    :class:`ProMPTask` on the iiwa: at every step ``ẍ`` drawn from the policy, ``q̈ = J⁺ (ẍ − J̇ q̇)`` held over
    the step (dt = 20 ms), n = 100 rollouts started from the ProMP's distribution at t = 0 (IK on the chart).

    Compared with the demonstrations at t = 0, ½, 1 s, on SO(3) itself: the Karcher mean of the reproduced
    orientations against the demonstrated one, and the RMS geodesic spread σ about it; in the chart, the
    reproduced covariance against the ProMP's (relative Frobenius error).  Measured on seeds 1–5: means
    0.002–0.032 rad apart, spread ratios 0.91–1.06 (σ 0.08–0.19 rad), chart covariances 11–28 % off — the
    Monte-Carlo noise of 100 rollouts (standard error of a mean ~σ/√n = 0.008–0.019 rad, of a spread ratio
    ~1/√(2n) = 7 %, of a 3 × 3 covariance ~√(2/n) = 14 %).  Asserted at about four standard errors: mean
    gap < 4σ/√n, spread ratio within 1 ± 4/√(2n), covariance error < 3·√(2/n) (= 0.42).  Without the
    policy's noise (``reproduce(noise=False)``) the spread ratios at ½ and 1 s are 0.47 and 0.23 (seed 1):
    the test fails then."""
    n = 100
    for tk, s in reproduce(n_rollouts=n).items():
        sigma = s["demo_spread"]
        assert s["mean_gap"] < 4 * sigma / np.sqrt(n), (tk, s)
        assert abs(s["spread_ratio"] - 1.0) < 4 / np.sqrt(2 * n), (tk, s)
        err = np.linalg.norm(s["C_rep"] - s["C_promp"]) / np.linalg.norm(s["C_promp"])
        assert err < 3 * np.sqrt(2 / n), (tk, err)
