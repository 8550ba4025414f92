"""The closed-form stochastic feedback controller of a ProMP (Eq. 3), in discrete time.

Contract (docs/promp.md, "The controller"): with ``ẍ ~ N(K y + k, Σ_u)`` held over one step of the
double integrator

    y' = A_d y + B_d ẍ,   A_d = [[I, dt I], [0, I]],   B_d = [[dt²/2 I], [dt I]],

and ``y_0 ~ N(μ_y(0), Σ_y(0))``, the state's mean and covariance at every
grid time ``t_k = k dt`` reproduce the ProMP's ``μ_y(t_k)``, ``Σ_y(t_k)``.

Derivation.  The plant is underactuated: only ``d`` of the ``2d``
directions of ``y'`` are reachable, ``range(B_d)``.  Pick the oblique
coordinates ``y = B_d u + [I; -(2c/dt) I] s`` with

    u = B_W⁺ y,   B_W⁺ = (B_dᵀ W B_d)⁻¹ B_dᵀ W,   W = diag(w_x I, I),  w_x = 4c/dt²,
    s = N y,      N = [I, 0] (I - B_d B_W⁺).

Then ``s' = g y`` with ``g = N A_d`` whatever the control (the plant keeps
``x' - x = dt (ẋ + ẋ')/2``, a trapezoid rule the ProMP breaks by ``O(dt³)``),
and ``u' = G y + k + ε`` with ``G = B_W⁺ A_d + K`` free.  Given the closed
loop's own propagated moments ``(m_k, P_k)`` and the ProMP's targets at
``t_{k+1}`` (``T_us = B_W⁺ Σ_{k+1} Nᵀ``, ``T_uu = B_W⁺ Σ_{k+1} B_W⁺ᵀ``), the
gains match every reachable moment exactly:

    mean:         G m_k + k = B_W⁺ μ_{k+1}
    Cov(u', s'):  G P_k gᵀ = T_us
    Var(u'):      G P_k Gᵀ + Σ_u = T_uu,   Σ_u ⪰ 0.

The solutions are ``G = G_min + λ Δ``: ``G_min = T_us (g P gᵀ)⁻¹ g`` (the
least feedback that gives the cross-covariance), ``Δ`` the part of the
ProMP's own regression ``G_reg = B_W⁺ C_kᵀ Σ_k⁻¹`` (``C_k = Ψ_k Σ_w Ψ_{k+1}ᵀ``,
the conditional ``y_{k+1} | y_k`` of Paraschos et al.) that leaves the
cross-covariance alone, ``Δ = (G_reg - G_min)(I - P gᵀ (g P gᵀ)⁻¹ g)``, and
``λ ∈ [0, 1]`` the largest value with ``Σ_u = S - λ² Δ P Δᵀ ⪰ 0``,
``S = T_uu - T_us (g P gᵀ)⁻¹ T_usᵀ`` (should ``S`` itself not be PSD — the
propagated ``g P gᵀ`` below the target — its negative part is clipped and
counted in :meth:`ProMPController.gain_report`).  ``λ = 1`` (the full ProMP regression)
whenever the ProMP is consistent with the plant; ``λ < 1`` only trims the
part of the feedback that would need a negative noise covariance.
``K = G - B_W⁺ A_d``.

What is left is the ``s`` coordinate, which no controller can set: its error
is the trapezoid defect of the ProMP, ``ρ_k = x_{k+1} - x_k - dt (ẋ_k +
ẋ_{k+1})/2`` (see :meth:`ProMPController.plant_defect`), and it decays by
``(1 - c)/(1 + c)`` per step.  ``c = 1`` is dead-beat but puts the defect into
the velocities scaled by ``2/dt``; small ``c`` lets position errors fade over
the time constant ``τ = dt / (2c)`` (default ``τ = duration / 4``), which is
what keeps the variances within 0.1 % at 1 ms (the errors measured are in
docs/promp.md).

Because ``m_k``, ``P_k`` are the closed loop's own propagated moments
(computed along the grid from ``μ_y(0)``, ``Σ_y(0)``), the reachable part of
any error is corrected at the next step instead of accumulating.  Every
inverse goes through an eigenvalue pseudo-inverse cut at ``rcond · λ_max`` (a
ProMP at rest or conditioned to a point has directions of zero variance, and
there the cross-covariances vanish too) — nothing is inverted blindly.

Stabilisation (off by default, see :class:`Stabilisation`) modifies ``K_k``
only; ``k_k`` and ``Σ_u,k`` are then recomputed along the propagation, so the
mean stays reproduced and only the covariance pays.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError
from ..linalg import pinv_psd, psd_clip, psd_part, psd_sqrt, sym

if TYPE_CHECKING:  # annotations only: the model builds its controller (ProMP.controller), not the reverse
    from .promp import ProMP

__all__ = ["GainReport", "ProMPController", "Stabilisation", "discrete_plant", "sample_closed_loop"]


def discrete_plant(dt: float, d: int) -> tuple[np.ndarray, np.ndarray]:
    """``(A_d, B_d)`` of the double integrator with the acceleration held over ``dt``."""
    I = np.eye(d)
    Z = np.zeros((d, d))
    A = np.block([[I, dt * I], [Z, I]])
    B = np.vstack([0.5 * dt * dt * I, dt * I])
    return A, B


@dataclass(frozen=True)
class Stabilisation:
    """Explicit limits on the exact gains; every field off by default.

    The exact gains follow the demonstrated variance: where it grows, the
    feedback is positive (it spreads the states as the demonstrations
    spread), and where the variance is near zero the gains are large.  A
    state pushed off the distribution is then amplified.  The paper's remedy
    is robust tracking (:class:`wbc.promp.robust.RobustController`,
    Eq. 10–12); these options change ``K`` itself.  After any change,
    ``k`` and ``Σ_u`` are recomputed along the propagation, so the *mean* is
    still reproduced; the *covariance* is not (a damped loop cannot spread
    the states as fast as the demonstrations did) — ``Σ_u`` makes up what it
    can, the rest shows as a variance error, measured by
    :meth:`ProMPController.reproduction_error` (docs/promp.md).

    sigma_floor : (σ_x, σ_v) or None
        Standard deviations added in quadrature to the positions and
        velocities of the covariances inverted for the gains
        (``Σ + diag(σ_x² I, σ_v² I)``).  Directions narrower than the floor
        get proportionally weaker feedback.  Units of the state.
    damping_only : bool
        Remove the positive part of the symmetric part of the position and of
        the velocity block (no positive position or velocity feedback):
        ``K_v ← K_v - V max(Λ, 0) Vᵀ`` with ``V Λ Vᵀ = (K_v + K_vᵀ)/2``.
    kp_limit, kd_limit : float or None
        Upper bounds on the spectral norm of the position block (1/s²) and of
        the velocity block (1/s); a block above its bound is scaled down.
    """

    sigma_floor: tuple[float, float] | None = None
    damping_only: bool = False
    kp_limit: float | None = None
    kd_limit: float | None = None

    def __post_init__(self) -> None:
        for name in ("kp_limit", "kd_limit"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v > 0):
                raise ConfigError(f"Stabilisation.{name} must be a positive number or None, got {v!r}")
        if self.sigma_floor is not None and (len(self.sigma_floor) != 2 or min(self.sigma_floor) < 0
                                             or not np.isfinite(self.sigma_floor).all()):
            raise ConfigError(f"Stabilisation.sigma_floor must be (σ_x, σ_v) >= 0, got {self.sigma_floor!r}")

    @property
    def active(self) -> bool:
        return self.sigma_floor is not None or self.limits_gains

    @property
    def limits_gains(self) -> bool:
        return self.damping_only or self.kp_limit is not None or self.kd_limit is not None

    def limit(self, K: np.ndarray, d: int) -> np.ndarray:
        """Apply ``damping_only`` and the norm limits to one ``(d, 2d)`` gain matrix (a copy)."""
        K = K.copy()
        for block, lim in ((0, self.kp_limit), (1, self.kd_limit)):
            sub = K[:, block * d:(block + 1) * d]
            if self.damping_only:
                w, V = np.linalg.eigh(0.5 * (sub + sub.T))
                if w[-1] > 0:
                    sub -= (V * np.clip(w, 0, None)) @ V.T
            if lim is not None:
                nrm = np.linalg.norm(sub, 2)
                if nrm > lim:
                    sub *= lim / nrm
            K[:, block * d:(block + 1) * d] = sub
        return K


def _largest_scale(S: np.ndarray, D: np.ndarray, rcond: float = 1e-12) -> float:
    """Largest ``λ ∈ [0, 1]`` with ``S - λ² D ⪰ 0`` for PSD ``S``, ``D``.

    ``λ² ≤ 1 / μ_max`` with ``μ_max`` the largest generalized eigenvalue of
    ``(D, S)``, computed on the range of ``S`` (eigenvalues of ``S`` floored at
    ``rcond · λ_max``).
    """
    w, V = np.linalg.eigh(S)
    top = max(w[-1], 0.0)
    if top == 0.0:
        return 0.0 if np.abs(D).max() > 0 else 1.0
    w = np.clip(w, rcond * top, None)
    Wh = V / np.sqrt(w)
    mu = float(np.linalg.eigvalsh(Wh.T @ D @ Wh)[-1])
    return 1.0 if mu <= 1.0 else 1.0 / np.sqrt(mu)


@dataclass
class GainReport:
    """Magnitudes and signs of the gains over the grid (for the stabilisation decision)."""

    max_abs_K: float
    max_abs_kp_diag: float
    max_abs_kd_diag: float
    frac_positive_velocity_feedback: float  #: steps where sym(K_v) has an eigenvalue > 0
    frac_positive_kd_diag: float             #: steps where some diagonal K_v entry is > 0
    frac_sigma_u_clipped: float              #: steps where Σ_u needed clipping to PSD
    max_sigma_u_clip: float                  #: largest |negative eigenvalue| clipped, relative to trace
    frac_regression_trimmed: float           #: steps with λ < 1 (module docstring)
    min_regression_scale: float              #: smallest λ over the grid

    def as_dict(self) -> dict:
        return dict(self.__dict__)


class ProMPController:
    """Gains of ``ẍ ~ N(K_k y + k_k, Σ_u,k)`` precomputed on the grid ``t_k = k dt``.

    Parameters
    ----------
    promp : ProMP
    dt : float
        Control period (s), ``0 < dt <= duration``.
    position_weight : float, optional
        ``c`` of the metric ``w_x = 4c/dt²`` (module docstring); default
        ``c = dt / (2 τ)`` with ``τ = duration / 4`` (clipped to 1).
    stabilisation : Stabilisation, optional
        Off by default.
    rcond : float
        Relative eigenvalue cut-off of the pseudo-inverse of ``P_k``.

    Attributes (arrays over the grid)
    ---------------------------------
    times (N+1,), K (N, d, 2d), k (N, d), Sigma_u (N, d, d),
    mean_acc (N, d) = K m + k, the mean acceleration along the nominal mean,
    ref_mean (N+1, 2d), ref_cov (N+1, 2d, 2d): the exactly propagated moments.

    As a policy (docs/promp.md, "Controllers as policies"): ``gains(t)`` does
    not depend on the state, and ``Σ_u`` is PSD by construction.
    """

    state_dependent = False      #: ``gains(t)`` takes the time only
    covariance_validated = True  #: every ``Σ_u,k`` was clipped to PSD when the table was built

    def __init__(self, promp: ProMP, dt: float, *, position_weight: float | None = None,
                 stabilisation: Stabilisation | None = None, rcond: float = 1e-12):
        dt = float(dt)
        if not (np.isfinite(dt) and 0 < dt <= promp.duration):
            raise ConfigError(f"dt must be in (0, duration={promp.duration:.6g}] s, got {dt!r}")
        self._options = {"position_weight": position_weight, "stabilisation": stabilisation, "rcond": rcond}
        if position_weight is None:
            position_weight = min(1.0, dt / (2.0 * (promp.duration / 4.0)))
        if not (np.isfinite(position_weight) and position_weight > 0):
            raise ConfigError(f"position_weight must be > 0, got {position_weight!r}")
        self.promp = promp
        self.dt = dt
        self.position_weight = float(position_weight)
        self.stabilisation = stabilisation or Stabilisation()
        self.rcond = float(rcond)
        d = promp.n_dims
        self.n_dims = d
        N = int(np.floor(promp.duration / dt + 1e-9))
        self.n_steps = N
        self.times = dt * np.arange(N + 1)
        self.A_d, self.B_d = discrete_plant(dt, d)
        c = self.position_weight
        # B_W⁺ = (B_dᵀ W B_d)⁻¹ B_dᵀ W with W = diag(4c/dt² I, I), per dimension
        # (2c/(dt²(1+c)), 1/(dt(1+c))).
        self.B_pinv = np.hstack([2 * c / (dt * dt * (1 + c)) * np.eye(d), 1 / (dt * (1 + c)) * np.eye(d)])
        self._precompute()

    # ---------------------------------------------------------------- precompute
    def _precompute(self) -> None:
        p, d, N = self.promp, self.n_dims, self.n_steps
        A, B, Bp = self.A_d, self.B_d, self.B_pinv
        I2 = np.eye(2 * d)
        Nm = (I2 - B @ Bp)[:d]                           # s = N y
        g = Nm @ A                                       # s' = g y
        BpA = Bp @ A
        mu = p.mean(self.times)                          # (N+1, 2d)
        Sig = p.cov(self.times)                          # (N+1, 2d, 2d)
        C = p.cross_cov(self.times[:-1], self.times[1:])  # C_k = Cov(y_k, y_{k+1})
        st = self.stabilisation
        floor = np.zeros((2 * d, 2 * d))
        if st.sigma_floor is not None:
            floor = np.diag(np.r_[np.full(d, st.sigma_floor[0] ** 2), np.full(d, st.sigma_floor[1] ** 2)])
        rc = self.rcond
        K = np.empty((N, d, 2 * d))
        k = np.empty((N, d))
        Su = np.empty((N, d, d))
        m = np.empty((N + 1, 2 * d))
        P = np.empty((N + 1, 2 * d, 2 * d))
        lam = np.ones(N)
        clipped = np.zeros(N)
        m[0], P[0] = mu[0], Sig[0]
        for i in range(N):
            Pi = P[i] + floor
            Sn = Sig[i + 1]
            Tus = Bp @ Sn @ Nm.T
            Tuu = Bp @ Sn @ Bp.T
            G_reg = Bp @ C[i].T @ pinv_psd(Sig[i] + floor, rc)   # ProMP regression of u' on y_k
            gPg_inv = pinv_psd(g @ Pi @ g.T, rc)
            G_min = Tus @ gPg_inv @ g
            Delta = (G_reg - G_min) @ (I2 - Pi @ g.T @ gPg_inv @ g)
            S = psd_part(Tus @ gPg_inv @ Tus.T * -1.0 + Tuu)
            D = Delta @ Pi @ Delta.T
            lam[i] = _largest_scale(S, sym(D))
            G = G_min + lam[i] * Delta
            K[i] = G - BpA
            k[i], Su[i], m[i + 1], P[i + 1], clipped[i] = _close_step(A, B, Bp, G, m[i], P[i], mu[i + 1], Tuu)
        self.K_exact = K.copy()
        if st.limits_gains:
            # Second pass: limit the exact gains, then re-derive k and Σ_u along
            # the propagation of the limited loop (the mean stays exact).
            for i in range(N):
                K[i] = st.limit(self.K_exact[i], d)
                Sn = Sig[i + 1]
                k[i], Su[i], m[i + 1], P[i + 1], clipped[i] = _close_step(A, B, Bp, K[i] + BpA, m[i], P[i],
                                                                          mu[i + 1], Bp @ Sn @ Bp.T)
        self.K, self.k, self.Sigma_u = K, k, Su
        self.ref_mean, self.ref_cov = m, P
        self.mean_acc = np.einsum("nij,nj->ni", K, m[:-1]) + k
        self.regression_scale = lam
        self._clipped = clipped
        for arr in (self.K, self.K_exact, self.k, self.Sigma_u, self.ref_mean, self.ref_cov, self.mean_acc, self.times,
                    self.regression_scale):
            arr.flags.writeable = False

    def with_promp(self, promp: ProMP) -> ProMPController:
        """The controller of another ProMP over the same dimensions (a conditioned one) with this one's
        options: ``promp.controller(dt, **options)`` with the ``dt``, ``position_weight`` (its default,
        if it was defaulted, recomputed from the new duration), ``stabilisation`` and ``rcond`` given here.
        The gain tables are computed afresh over the whole grid (module docstring: they follow the
        closed loop's moments from ``t = 0``), so the result is the controller built from scratch."""
        if promp.n_dims != self.n_dims:
            raise ConfigError(f"with_promp: the controller is over {self.n_dims} dimensions, the ProMP over "
                              f"{promp.n_dims}")
        return ProMPController(promp, self.dt, **self._options)

    def reproduction_error(self, reference: ProMP | None = None) -> dict[str, float]:
        """Worst-case reproduction error of the exact propagation over the grid.

        ``mean``: max |m_k - μ(t_k)| / σ_ref(t_k) over steps and state entries;
        ``var``: max |P_k,ii - Σ_ii(t_k)| / Σ_ii(t_k); ``var_ref``: the same
        relative to the variance of ``reference`` (default the ProMP itself),
        for conditioned ProMPs whose variance collapses at the via-point.
        """
        p = self.promp
        ref = reference or p
        m, P = self.propagate()
        var = np.einsum("tii->ti", p.cov(self.times))
        var_ref = np.einsum("tii->ti", ref.cov(self.times))
        pv = np.einsum("tii->ti", P)
        return {"mean": float((np.abs(m - p.mean(self.times)) / np.sqrt(var_ref)).max()),
                "var": float((np.abs(pv - var) / var).max()),
                "var_ref": float((np.abs(pv - var) / var_ref).max())}

    def plant_defect(self) -> np.ndarray:
        """The ProMP mean's trapezoid defect per step in units of its σ, ``(N, 2d)``.

        ``ρ_k = μx_{k+1} - μx_k - dt (μẋ_k + μẋ_{k+1}) / 2`` is what the plant
        cannot follow; columns ``:d`` give ``|ρ| / σ_x(t_{k+1})`` (if the
        positions absorb it in one step), ``d:`` give ``|ρ| / dt / σ_ẋ``
        (if the velocities absorb it).  No controller of this plant tracks
        the mean much better than the smaller of the two over a step.
        """
        d, dt = self.n_dims, self.dt
        mu = self.promp.mean(self.times)
        sd = np.sqrt(np.einsum("tii->ti", self.promp.cov(self.times)))
        rho = np.abs(mu[1:, :d] - mu[:-1, :d] - 0.5 * dt * (mu[1:, d:] + mu[:-1, d:]))
        return np.hstack([rho / sd[1:, :d], rho / dt / sd[1:, d:]])

    # ------------------------------------------------------------------- lookup
    def index(self, t: float) -> int:
        """Grid step used at time ``t``: the nearest ``t_k``, clipped to ``[0, N-1]``."""
        i = int(t / self.dt + 0.5)
        return 0 if i < 0 else (self.n_steps - 1 if i >= self.n_steps else i)

    def gains(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(K, k, Σ_u)`` at the grid step nearest to ``t``: ``ẍ ~ N(K y + k, Σ_u)`` (Eq. 3).

        ``K`` is ``(d, 2d)`` (1/s² on positions, 1/s on velocities), ``k``
        ``(d,)`` and ``Σ_u`` ``(d, d)`` in acceleration units.  Read-only views,
        no computation: a table lookup.
        """
        i = self.index(t)
        return self.K[i], self.k[i], self.Sigma_u[i]

    def acceleration(self, t: float, y: ArrayLike) -> np.ndarray:
        """Mean acceleration ``K y + k`` at ``t`` for the state ``y = [x, ẋ]``."""
        i = self.index(t)
        return self.K[i] @ np.asarray(y, dtype=float) + self.k[i]

    # ------------------------------------------------------------- propagation
    def propagate(self, mean0: ArrayLike | None = None, cov0: ArrayLike | None = None,
                  disturbance: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Exact closed-loop mean and covariance over the grid through the discrete plant.

        Starts from ``(mean0, cov0)`` (default the ProMP's at t = 0); an
        optional ``(N, d)`` or ``(d,)`` acceleration ``disturbance`` is added
        at every step.  Returns ``(N+1, 2d)`` and ``(N+1, 2d, 2d)``.
        """
        p = self.promp
        m = p.mean(0.0) if mean0 is None else np.asarray(mean0, dtype=float)
        P = p.cov(0.0) if cov0 is None else np.asarray(cov0, dtype=float)
        dist = np.zeros((self.n_steps, self.n_dims)) if disturbance is None else \
            np.broadcast_to(np.asarray(disturbance, dtype=float), (self.n_steps, self.n_dims))
        A, B = self.A_d, self.B_d
        ms, Ps = [m], [P]
        for i in range(self.n_steps):
            F = A + B @ self.K[i]
            m = F @ m + B @ (self.k[i] + dist[i])
            P = F @ P @ F.T + B @ self.Sigma_u[i] @ B.T
            ms.append(m)
            Ps.append(P)
        return np.asarray(ms), np.asarray(Ps)

    def rollout(self, n: int, rng: np.random.Generator | int | None = None, y0: ArrayLike | None = None,
                disturbance: ArrayLike | None = None, noise: bool = True) -> np.ndarray:
        """``n`` sampled closed-loop trajectories, ``(n, N+1, 2d)``: :func:`sample_closed_loop` with
        ``ẍ = K_k y + k_k`` (+ noise of covariance ``Σ_u,k`` unless ``noise=False``)."""
        K, k = self.K, self.k
        return sample_closed_loop(self, lambda i, y: y @ K[i].T + k[i], n, rng, y0, disturbance, noise)

    @cached_property
    def noise_root(self) -> np.ndarray:
        """``Σ_u,k^{1/2}`` per grid step, ``(N, d, d)`` (the symmetric root, :func:`wbc.linalg.psd_sqrt`);
        computed when first read."""
        roots = np.empty_like(self.Sigma_u)
        for i in range(self.n_steps):
            roots[i] = psd_sqrt(self.Sigma_u[i])
        roots.flags.writeable = False
        return roots

    # -------------------------------------------------------------- diagnostics
    def gain_report(self) -> GainReport:
        """How violent the gains are: see :class:`GainReport`."""
        d = self.n_dims
        Kp, Kv = self.K[:, :, :d], self.K[:, :, d:]
        idx = np.arange(d)
        sym = 0.5 * (Kv + np.swapaxes(Kv, 1, 2))
        lam = np.linalg.eigvalsh(sym)[:, -1]
        tol = 1e-9 * max(float(np.abs(Kv).max(initial=0.0)), 1e-300)
        return GainReport(
            max_abs_K=float(np.abs(self.K).max()),
            max_abs_kp_diag=float(np.abs(Kp[:, idx, idx]).max()),
            max_abs_kd_diag=float(np.abs(Kv[:, idx, idx]).max()),
            frac_positive_velocity_feedback=float(np.mean(lam > tol)),
            frac_positive_kd_diag=float(np.mean((Kv[:, idx, idx] > tol).any(axis=1))),
            frac_sigma_u_clipped=float(np.mean(self._clipped > 1e-12)),
            max_sigma_u_clip=float(self._clipped.max(initial=0.0)),
            frac_regression_trimmed=float(np.mean(self.regression_scale < 1.0 - 1e-12)),
            min_regression_scale=float(self.regression_scale.min(initial=1.0)),
        )

    def __repr__(self) -> str:
        return (f"ProMPController(dt={self.dt:g} s, steps={self.n_steps}, c={self.position_weight:.3g}, "
                f"stabilised={self.stabilisation.active})")


class _Step(NamedTuple):
    k: np.ndarray        #: feed-forward k_k, (d,)
    Sigma_u: np.ndarray  #: noise covariance Σ_u,k, (d, d)
    mean: np.ndarray     #: propagated mean m_{k+1}, (2d,)
    cov: np.ndarray      #: propagated covariance P_{k+1}, (2d, 2d)
    clipped: float       #: |most negative eigenvalue| of Σ_u before clipping, relative to Σ|λ| (0: none)


def _close_step(A: np.ndarray, B: np.ndarray, Bp: np.ndarray, G: np.ndarray, m: np.ndarray, P: np.ndarray,
                mu_next: np.ndarray, Tuu: np.ndarray) -> _Step:
    """Feed-forward, noise and propagation of one step for the reachable gain ``G`` (module docstring).

    ``Σ_u = T_uu − G P Gᵀ`` (clipped to PSD, :func:`wbc.linalg.psd_clip`), ``k = B_W⁺ μ_{k+1} − G m``
    (so that ``G m + k = B_W⁺ μ_{k+1}``), and with ``F = A_d + B_d (G − B_W⁺ A_d)``, the closed loop
    ``m' = F m + B_d k``, ``P' = F P Fᵀ + B_d Σ_u B_dᵀ``.
    """
    R, w = psd_clip(sym(Tuu - G @ P @ G.T))
    clipped = -w[0] / max(np.abs(w).sum(), 1e-300) if w[0] < -1e-12 * max(np.abs(w).max(), 1e-300) else 0.0
    k = Bp @ mu_next - G @ m
    F = A + B @ (G - Bp @ A)
    return _Step(k, R, F @ m + B @ k, sym(F @ P @ F.T + B @ R @ B.T), clipped)


def sample_closed_loop(ctrl: ProMPController, acceleration: Callable[[int, np.ndarray], np.ndarray], n: int,
                       rng: np.random.Generator | int | None = None, y0: ArrayLike | None = None,
                       disturbance: ArrayLike | None = None, noise: bool = True) -> np.ndarray:
    """``n`` trajectories of a law over ``ctrl``'s grid through its discrete plant, ``(n, N+1, 2d)``.

    At step ``k`` the states ``Y`` (n, 2d) get ``ẍ = acceleration(k, Y) + disturbance_k + Σ_u,k^{1/2} z``
    (``z`` standard normal, left out with ``noise=False``), held over the step:
    ``y' = A_d y + B_d ẍ``.  ``y0`` is ``(2d,)`` or ``(n, 2d)``; default: drawn from the ProMP at
    t = 0 with its symmetric root.  ``disturbance`` (acceleration units) is ``(N, d)`` or ``(d,)``.
    """
    rng = np.random.default_rng(rng)
    p, d, N = ctrl.promp, ctrl.n_dims, ctrl.n_steps
    if y0 is None:
        y = p.mean(0.0) + rng.standard_normal((n, 2 * d)) @ psd_sqrt(p.cov(0.0))  # the root is symmetric
    else:
        y = np.broadcast_to(np.asarray(y0, dtype=float), (n, 2 * d)).copy()
    dist = np.zeros((N, d)) if disturbance is None else \
        np.broadcast_to(np.asarray(disturbance, dtype=float), (N, d))
    roots = ctrl.noise_root if noise else None
    A, B = ctrl.A_d, ctrl.B_d
    out = np.empty((n, N + 1, 2 * d))
    out[:, 0] = y
    for i in range(N):
        u = acceleration(i, y) + dist[i]
        if roots is not None:
            u = u + rng.standard_normal((n, d)) @ roots[i].T
        y = y @ A.T + u @ B.T
        out[:, i + 1] = y
    return out
