"""Probabilistic Movement Primitives: learning (Eq. 1), the state distribution
(Eq. 2), sampling and conditioning on via-points.

Notation (the paper's, Sec. III-A).  ``d`` dimensions, ``n`` basis functions
per dimension.  The weights of one trajectory are stacked dimension-major,
``w = [w_1; …; w_d]`` with ``w_j ∈ R^n`` (index ``j * n + i``).  The state is
``y_t = [x_t; ẋ_t] ∈ R^{2d}`` (positions first, then velocities per second)
and ``y_t = Ψ_t w`` with

    Ψ_t = [ I_d ⊗ φ(t)ᵀ ]      φ   the normalized basis at phase t / T,
          [ I_d ⊗ φ̇(t)ᵀ ]      φ̇ = dφ/dt (1/s).

``p(w) = N(μ_w, Σ_w)`` (Eq. 1) gives ``p(y_t) = N(Ψ_t μ_w, Ψ_t Σ_w Ψ_tᵀ)``
(Eq. 2).  Nothing here knows of robots: a ProMP over end-effector
coordinates is conditioned in task space exactly like one over joints.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import block_diag

from .. import npzfile
from ..errors import ConfigError, InputError, ShapeError, WbcError
from ..linalg import pinv_psd, psd_sqrt, sym
from ..validation import as_covariance, as_matrix, as_vector
from .basis import GaussianBasis
from .controller import ProMPController

#: The file format of ProMPs and libraries of them (see :mod:`wbc.promp.io` for its entries).
FORMAT_NAME = "wbc.promp"
#: Version of that format this code writes (and the newest it reads).
FORMAT_VERSION = 1

#: Times may exceed ``[0, duration]`` by this fraction of the duration (round-off).
TIME_TOL = 1e-9


class PriorWarning(UserWarning):
    """The weight covariance is dominated by the prior (few demonstrations)."""


@dataclass(frozen=True)
class ViaPoint:
    """``A y_t ~ N(value, cov)``: an observation of a linear map of the state at ``t``.

    ``A`` is ``(m, 2d)`` over ``y = [x, ẋ]``; a selection of rows of the
    identity conditions on chosen positions or velocities.  ``cov`` may be
    zero (a hard via-point) if the ProMP's own variance there is positive.
    """

    t: float
    A: np.ndarray
    value: np.ndarray
    cov: np.ndarray


def _check_time(t: ArrayLike, duration: float, what: str) -> np.ndarray:
    tt = np.asarray(t, dtype=float)
    if not np.isfinite(tt).all():
        raise InputError(f"{what}: time holds NaN or inf")
    lo, hi = -TIME_TOL * duration, duration * (1 + TIME_TOL)
    if tt.size and (tt.min() < lo or tt.max() > hi):
        raise InputError(
            f"{what}: time {float(tt.min() if tt.min() < lo else tt.max()):.6g} s is outside the "
            f"ProMP's range [0, {duration:.6g}] s"
        )
    return np.clip(tt, 0.0, duration)


def demo_weights(times: Sequence[ArrayLike], demos: Sequence[ArrayLike], basis: GaussianBasis,
                 ridge: float = 1e-8) -> tuple[np.ndarray, list[float], np.ndarray]:
    """Per-demonstration weights by regularized least squares.

    Each demonstration ``i`` is mapped to the phase ``z = (t - t_0)/(t_end - t_0)``
    (a new array; the caller's are never modified) and fitted with
    ``W_i = (ΦᵀΦ + ridge·T_i·I)⁻¹ Φᵀ Y_i``.  Returns ``W`` ``(N, d n)``
    (dimension-major), the durations (s) and all samples stacked ``(Σ T_i, d)``.
    Raises the :mod:`wbc.errors` exception that names the bad input.
    """
    if len(times) != len(demos):
        raise ShapeError(f"got {len(times)} time arrays but {len(demos)} demonstrations")
    if len(demos) == 0:
        raise InputError("need at least one demonstration")
    if not (ridge >= 0 and np.isfinite(ridge)):
        raise ConfigError(f"ridge must be >= 0, got {ridge!r}")
    n = basis.n_basis
    d = None
    weights, durations, values = [], [], []
    for i, (t_i, y_i) in enumerate(zip(times, demos)):
        t_i = as_vector(t_i, f"times[{i}]")
        y_i = np.asarray(y_i, dtype=float)
        if y_i.ndim == 1:
            y_i = y_i[:, None]
        y_i = as_matrix(y_i, f"demos[{i}]")
        if d is None:
            d = y_i.shape[1]
        if y_i.shape[1] != d:
            raise ShapeError(f"demos[{i}] has {y_i.shape[1]} dimensions, demos[0] has {d}")
        if y_i.shape[0] != t_i.shape[0]:
            raise ShapeError(f"demos[{i}] has {y_i.shape[0]} samples but times[{i}] has {t_i.shape[0]}")
        if t_i.shape[0] < 2:
            raise InputError(f"demos[{i}] has {t_i.shape[0]} time sample(s); need at least two")
        if not (np.diff(t_i) > 0).all():
            raise InputError(f"times[{i}] must be strictly increasing")
        dur = float(t_i[-1] - t_i[0])
        z = (t_i - t_i[0]) / dur
        Phi = basis(z, 0)[0]
        G = Phi.T @ Phi + ridge * t_i.shape[0] * np.eye(n)
        W = np.linalg.solve(G, Phi.T @ y_i)  # (n, d)
        weights.append(W.T.reshape(-1))
        durations.append(dur)
        values.append(y_i)
    return np.asarray(weights), durations, np.concatenate(values)


def check_dim_names(names: object, n_dims: int, what: str) -> tuple[str, ...]:
    """``names`` as a tuple of ``n_dims`` distinct non-empty strings; :class:`InputError` naming ``what`` otherwise."""
    if isinstance(names, (str, bytes)) or not hasattr(names, "__iter__"):
        raise InputError(f"{what}: dim_names must be a list of {n_dims} strings, got {names!r}")
    names = tuple(str(n) if isinstance(n, np.str_) else n for n in names)
    if len(names) != n_dims:
        raise InputError(f"{what}: dim_names has {len(names)} names for {n_dims} dimensions: {list(names)}")
    for name in names:
        if not isinstance(name, str) or not name.strip():
            raise InputError(f"{what}: every dimension name must be a non-empty string, got {name!r}")
    if len(set(names)) != len(names):
        repeated = sorted({n for n in names if names.count(n) > 1})
        raise InputError(f"{what}: dimension names repeat: {repeated}")
    return names


def data_scale(stacked: np.ndarray) -> np.ndarray:
    """Per-dimension scale of the data for the prior: the std over all samples (or max |y|, or 1)."""
    s = stacked.std(axis=0)
    return np.where(s > 0, s, np.maximum(np.abs(stacked).max(axis=0), 1.0))


def weight_distribution(W: np.ndarray, scale: np.ndarray, n_basis: int, *, prior_scale: float = 0.01,
                        prior_strength: float = 1.0, shrinkage: float = 0.0,
                        shrinkage_target: str = "blocks") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(μ_w, Σ_w, s)`` of Eq. 1 from per-demonstration weights ``W`` ``(N, d n)``, as :meth:`ProMP.fit`
    estimates them (its docstring gives the formulas): the mean, the prior-regularised scatter
    ``(Σ_i (w_i − μ_w)(w_i − μ_w)ᵀ + κ Σ_0) / (N − 1 + κ)`` with ``Σ_0 = diag_j(s_j²) ⊗ I_n``,
    ``s = prior_scale × scale`` (``scale`` the per-dimension data scale, :func:`data_scale`), shrunk by
    ``shrinkage`` towards ``shrinkage_target``.  Raises :class:`ConfigError` / :class:`InputError` naming a
    bad setting.  :func:`wbc.promp.selection.cross_validate` calls it on shared weights."""
    if not (prior_scale > 0 and np.isfinite(prior_scale)):
        raise ConfigError(f"prior_scale must be > 0, got {prior_scale!r}")
    if not (prior_strength >= 0 and np.isfinite(prior_strength)):
        raise ConfigError(f"prior_strength must be >= 0, got {prior_strength!r}")
    N, n = W.shape[0], int(n_basis)
    d = W.shape[1] // n
    if N == 1 and prior_strength == 0:
        raise InputError("one demonstration and prior_strength=0: the covariance is undefined; "
                         "use prior_strength > 0")
    mean_w = W.mean(axis=0)
    scatter = (W - mean_w).T @ (W - mean_w)
    prior_std = prior_scale * scale
    Sigma0 = np.kron(np.diag(prior_std**2), np.eye(n))
    cov_w = sym((scatter + prior_strength * Sigma0) / (N - 1 + prior_strength))
    if not (0.0 <= shrinkage <= 1.0):
        raise ConfigError(f"shrinkage must be in [0, 1], got {shrinkage!r}")
    if shrinkage_target not in ("blocks", "diagonal"):
        raise ConfigError(f"shrinkage_target must be 'blocks' or 'diagonal', got {shrinkage_target!r}")
    if shrinkage:
        if shrinkage_target == "diagonal":
            target = np.diag(np.diag(cov_w))
        else:
            target = cov_w * np.kron(np.eye(d), np.ones((n, n)))
        cov_w = (1.0 - shrinkage) * cov_w + shrinkage * target
    return mean_w, cov_w, prior_std


def stack_via_points(p: "ProMP", via_points: Sequence[ViaPoint]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(H, y, R)`` of via-points ``A_k y_{t_k} ~ N(value_k, cov_k)`` as one observation of the
    weights of ``p``: ``H`` the stacked ``A_k Ψ_{t_k}``, ``y`` the stacked values, ``R`` the
    block-diagonal covariances (so that ``y ~ N(H w, R)``)."""
    H = np.concatenate([vp.A @ p.psi(vp.t) for vp in via_points])
    y = np.concatenate([vp.value for vp in via_points])
    return H, y, block_diag(*[vp.cov for vp in via_points])


class ProMP:
    """A Gaussian over basis-function weights (Eq. 1) and the state distribution it implies (Eq. 2).

    Build one with :meth:`fit` (from demonstrations) or the constructor (from
    a known weight distribution).  Instances are immutable: conditioning and
    retiming return new ProMPs.

    Parameters
    ----------
    basis : GaussianBasis
        The ``n`` basis functions per dimension.
    n_dims : int
        ``d``, the number of positions.
    duration : float
        Nominal duration ``T`` in seconds; times run over ``[0, T]``.
    mean_w : (d n,) array
    cov_w : (d n, d n) symmetric PSD array
    info : dict, optional
        Provenance (number of demonstrations, prior used); saved with the ProMP.
        ``info["dim_names"]``, if present, names the ``d`` dimensions
        (:attr:`dim_names`); it must be ``d`` distinct non-empty strings.
    """

    def __init__(self, basis: GaussianBasis, n_dims: int, duration: float, mean_w: ArrayLike,
                 cov_w: ArrayLike, info: dict | None = None):
        if not isinstance(basis, GaussianBasis):
            raise ConfigError(f"basis must be a GaussianBasis, got {type(basis).__name__}")
        if int(n_dims) < 1:
            raise ConfigError(f"n_dims must be >= 1, got {n_dims!r}")
        duration = float(duration)
        if not (np.isfinite(duration) and duration > 0):
            raise ConfigError(f"duration must be a positive finite number of seconds, got {duration!r}")
        self.basis = basis
        self.n_dims = int(n_dims)
        self.duration = duration
        nw = self.n_dims * basis.n_basis
        self.mean_w = as_vector(mean_w, "ProMP mean_w", nw).copy()
        self.cov_w = as_covariance(cov_w, "ProMP cov_w", nw).copy()
        self.mean_w.flags.writeable = False
        self.cov_w.flags.writeable = False
        self.info = dict(info or {})
        if "dim_names" in self.info:
            self.info["dim_names"] = list(check_dim_names(self.info["dim_names"], self.n_dims, "ProMP info"))

    @property
    def dim_names(self) -> tuple[str, ...]:
        """The names of the ``d`` position dimensions (``info["dim_names"]``; default ``x0 … x{d-1}``).

        Conditioning and retiming keep them; :meth:`save` stores them in the ``info`` entry.
        """
        names = self.info.get("dim_names")
        return tuple(names) if names is not None else tuple(f"x{j}" for j in range(self.n_dims))

    # ------------------------------------------------------------------ learning
    @classmethod
    def fit(cls, times: Sequence[ArrayLike], demos: Sequence[ArrayLike], n_basis: int = 15, *,
            width: float = 1.0, ridge: float = 1e-8, prior_scale: float = 0.01,
            prior_strength: float = 1.0, duration: float | None = None, shrinkage: float = 0.0,
            shrinkage_target: str = "blocks", dim_names: Sequence[str] | None = None) -> "ProMP":
        """Learn a ProMP from demonstrations (Eq. 1).

        Parameters
        ----------
        times : list of (T_i,) arrays, seconds, strictly increasing
        demos : list of (T_i, d) arrays (a (T_i,) array is taken as d = 1)
            Lengths and durations may differ: each demonstration is mapped to
            the phase ``z = (t - t_0) / (t_end - t_0)``.
        n_basis : int
            Basis functions per dimension.
        width : float
            Basis width in units of the centre spacing.
        ridge : float
            Regularization of the per-demonstration least squares,
            ``w_i = (ΦᵀΦ + ridge·T_i·I)⁻¹ Φᵀ Y_i`` (relative to the number of
            samples ``T_i``).
        prior_scale, prior_strength : float
            The weight covariance is the posterior-mean-like estimate

                Σ_w = (Σ_i (w_i - μ_w)(w_i - μ_w)ᵀ + κ Σ_0) / (N - 1 + κ),

            with ``κ = prior_strength`` pseudo-demonstrations of an isotropic
            prior ``Σ_0 = diag_j(s_j²) ⊗ I_n``, ``s_j = prior_scale × (std of
            dimension j over all samples of all demonstrations)``.  The prior
            makes Σ_w positive definite however few demonstrations there are
            (a full cross-dimensional Σ_w from N demonstrations has rank ≤ N-1
            otherwise); with ``N = 1`` Σ_w *is* the prior.  A
            :class:`PriorWarning` says so when ``N < 5``.  ``prior_strength=0``
            gives the plain sample covariance (needs N ≥ 2).
        duration : float, optional
            Nominal duration (s); default the mean of the demonstrations'.
        shrinkage : float in [0, 1]
            ``ρ`` of a shrinkage of Σ_w towards a structured target,
            ``Σ_w ← (1 − ρ) Σ_w + ρ T(Σ_w)`` (default 0: off).  N
            demonstrations give a scatter of rank ≤ N − 1 over the d·n
            weights; under it one dimension's next acceleration is nearly
            determined by the state of all, so the controller's Σ_u — what
            prioritization compares — collapses onto the prior Σ_0 instead of
            following the demonstrated variability.
        shrinkage_target : "blocks" (default) or "diagonal"
            ``T``: the per-dimension blocks of Σ_w (the cross-dimension
            correlations are damped, each dimension's own covariance — and so
            its variance profile over time — is kept exactly), or its diagonal
            (also damps the correlations between neighbouring weights of one
            dimension, which carry the dips of the variance, so a tight point
            of the demonstrations widens; docs/promp.md).
        dim_names : list of d strings, optional
            Names of the dimensions (e.g. ``["x", "y", "z"]``), kept as
            :attr:`dim_names` and saved with the ProMP.
        """
        basis = GaussianBasis(int(n_basis), float(width))
        if not (prior_scale > 0 and np.isfinite(prior_scale)):
            raise ConfigError(f"prior_scale must be > 0, got {prior_scale!r}")
        if not (prior_strength >= 0 and np.isfinite(prior_strength)):
            raise ConfigError(f"prior_strength must be >= 0, got {prior_strength!r}")
        W, durations, stacked = demo_weights(times, demos, basis, ridge)
        N, d, n = W.shape[0], stacked.shape[1], basis.n_basis
        mean_w, cov_w, prior_std = weight_distribution(W, data_scale(stacked), n, prior_scale=prior_scale,
                                                       prior_strength=prior_strength, shrinkage=shrinkage,
                                                       shrinkage_target=shrinkage_target)
        if N < 5:
            warnings.warn(
                f"ProMP.fit: only {N} demonstration(s); the weight covariance is largely the prior "
                f"Σ_0 = diag(({', '.join(f'{v:.3g}' for v in prior_std)})²) ⊗ I (prior_scale={prior_scale}, "
                f"prior_strength={prior_strength}), not learned variability",
                PriorWarning, stacklevel=2)
        info = {"n_demos": N, "prior_std": prior_std.tolist(), "prior_strength": float(prior_strength),
                "ridge": float(ridge), "demo_durations": durations, "shrinkage": float(shrinkage),
                "shrinkage_target": shrinkage_target}
        if dim_names is not None:
            info["dim_names"] = list(check_dim_names(dim_names, d, "ProMP.fit"))
        T = float(np.mean(durations)) if duration is None else float(duration)
        if not (np.isfinite(T) and T > 0):
            raise ConfigError(f"duration must be a positive finite number of seconds, got {duration!r}")
        # Σ_w is symmetric PSD by construction (a scatter plus κ Σ_0, a convex combination
        # with its diagonal): no re-validation.
        return cls._trusted(basis, d, T, mean_w, cov_w, info)

    # ---------------------------------------------------------- state distribution
    @property
    def n_weights(self) -> int:
        return self.n_dims * self.basis.n_basis

    def psi(self, t: ArrayLike) -> np.ndarray:
        """``Ψ_t``: ``(2d, d n)`` for a scalar ``t``, ``(len(t), 2d, d n)`` for an array."""
        scalar = np.ndim(t) == 0
        B = self._basis_rows(t)  # (2, T, n)
        d, n = self.n_dims, self.basis.n_basis
        Psi = np.zeros((B.shape[1], 2 * d, d * n))
        for j in range(d):
            Psi[:, j, j * n:(j + 1) * n] = B[0]
            Psi[:, d + j, j * n:(j + 1) * n] = B[1]
        return Psi[0] if scalar else Psi

    def _basis_rows(self, t: ArrayLike) -> np.ndarray:
        """``[φ(t); φ̇(t)]``: ``(2, len(t), n)``, the one block that ``Ψ_t = [I_d ⊗ φᵀ; I_d ⊗ φ̇ᵀ]`` repeats."""
        return self.basis.in_time(_check_time(np.atleast_1d(t), self.duration, "ProMP"), self.duration, 1)

    def _rows_major(self, M: np.ndarray) -> np.ndarray:
        """``M_r[m, (i, :)] = M[i n + m, :]``: ``M`` (d n, k) laid out for :meth:`_times_weights`, (n, d k)."""
        d, n, k = self.n_dims, self.basis.n_basis, M.shape[1]
        return M.reshape(d, n, k).transpose(1, 0, 2).reshape(n, d * k)

    def _times_weights(self, B: np.ndarray, M: np.ndarray, Mr: np.ndarray | None = None) -> np.ndarray:
        """``Ψ_t M`` for the basis rows ``B`` (2, T, n) of :meth:`_basis_rows` and ``M`` (d n, k), as
        ``(2, T, d, k)``: ``[a, t, i, :]`` is row ``a d + i`` of ``Ψ_t M``.

        Row ``i`` of ``I_d ⊗ φᵀ`` reads only the weights ``i n … i n + n - 1``, so with ``M_r[m, i, :] =
        M[i n + m, :]`` the product is one ``(2T, n) @ (n, d k)`` matrix product: ``d k n`` operations per
        time and row block instead of the dense ``d · d n · k``."""
        d, n = self.n_dims, self.basis.n_basis
        T, k = B.shape[1], M.shape[1]
        Mr = self._rows_major(M) if Mr is None else Mr
        return (B.reshape(2 * T, n) @ Mr).reshape(2, T, d, k)

    def _chunk(self) -> int:
        """Times per chunk of :meth:`cross_cov`: one ``Ψ_t Σ_w`` block (chunk, 2d, d n) near 32 MB."""
        return max(1, (32 << 20) // (2 * self.n_dims * self.n_weights * 8))

    def mean(self, t: ArrayLike) -> np.ndarray:
        """``μ_y(t) = Ψ_t μ_w`` (Eq. 2): ``(2d,)`` = [positions, velocities per second]; batched over t."""
        B = self._basis_rows(t)
        out = self._times_weights(B, np.asarray(self.mean_w)[:, None])[..., 0]   # (2, T, d)
        out = out.transpose(1, 0, 2).reshape(B.shape[1], 2 * self.n_dims)
        return out[0] if np.ndim(t) == 0 else out

    def cov(self, t: ArrayLike) -> np.ndarray:
        """``Σ_y(t) = Ψ_t Σ_w Ψ_tᵀ`` (Eq. 2): ``(2d, 2d)``; ``(len(t), 2d, 2d)`` for an array of t."""
        S = self.cross_cov(t, t)
        return 0.5 * (S + np.swapaxes(S, -1, -2))

    def cross_cov(self, t: ArrayLike, s: ArrayLike) -> np.ndarray:
        """``Cov(y_t, y_s) = Ψ_t Σ_w Ψ_sᵀ`` (batched over t, s of equal length; a scalar pair gives one matrix).

        From Ψ's Kronecker structure, in time chunks: ``Z = Ψ_t Σ_w`` by :meth:`_times_weights`, then
        ``[Z Ψ_sᵀ]_{(a,i),(b,j)} = Σ_m Z[a, i, j n + m] φ^{(b)}_m(s)`` with ``φ^{(0)} = φ``, ``φ^{(1)} = φ̇``."""
        Bt, Bs = self._basis_rows(t), self._basis_rows(s)
        if Bt.shape != Bs.shape:
            raise ShapeError(f"cross_cov: t and s must have the same length, got {Bt.shape[1]} and {Bs.shape[1]}")
        d, n, T = self.n_dims, self.basis.n_basis, Bt.shape[1]
        W, c = np.asarray(self.cov_w), self._chunk()
        Wr = self._rows_major(W)
        out = np.empty((T, 2, d, 2, d))
        for a in range(0, T, c):
            b = min(T, a + c)
            Z = self._times_weights(Bt[:, a:b], W, Wr).reshape(2, b - a, d, d, n)
            out[a:b] = np.einsum("atijm,btm->taibj", Z, Bs[:, a:b])
        out = out.reshape(T, 2 * d, 2 * d)
        return out[0] if np.ndim(t) == 0 and np.ndim(s) == 0 else out

    def sample(self, n_samples: int, t: ArrayLike, rng: np.random.Generator | int | None = None,
               velocities: bool = False) -> np.ndarray:
        """Trajectories ``Ψ_t w`` with ``w ~ N(μ_w, Σ_w)``: ``(n_samples, len(t), d)`` positions,
        or ``(n_samples, len(t), 2d)`` states if ``velocities``."""
        rng = np.random.default_rng(rng)
        L = psd_sqrt(np.asarray(self.cov_w))
        w = self.mean_w + rng.standard_normal((int(n_samples), self.n_weights)) @ L.T
        Y = np.einsum("tab,sb->sta", self.psi(np.atleast_1d(t)), w)
        return Y if velocities else Y[..., : self.n_dims]

    def retimed(self, duration: float) -> "ProMP":
        """The same weight distribution replayed over ``duration`` seconds (velocities rescale)."""
        duration = float(duration)
        if not (np.isfinite(duration) and duration > 0):
            raise ConfigError(f"duration must be a positive finite number of seconds, got {duration!r}")
        return ProMP._trusted(self.basis, self.n_dims, duration, self.mean_w, self.cov_w, dict(self.info))

    # ------------------------------------------------------------- conditioning
    def via_point(self, t: float, y: ArrayLike, cov: ArrayLike = 0.0, dims: Sequence[int] | None = None) -> ViaPoint:
        """A :class:`ViaPoint` on entries ``dims`` of ``y_t = [x, ẋ]`` (default: all positions)."""
        if dims is None:
            dims = list(range(self.n_dims))
        dims = [int(i) for i in np.atleast_1d(np.asarray(dims))]
        for i in dims:
            if not 0 <= i < 2 * self.n_dims:
                raise InputError(f"dims entry {i} is out of range for a state of {2 * self.n_dims} entries "
                                 f"(positions 0..{self.n_dims - 1}, velocities {self.n_dims}..{2 * self.n_dims - 1})")
        if len(set(dims)) != len(dims):
            raise InputError(f"dims has repeated entries: {dims}")
        A = np.eye(2 * self.n_dims)[dims]
        return self.linear_via_point(t, A, y, cov)

    def linear_via_point(self, t: float, A: ArrayLike, y: ArrayLike, cov: ArrayLike = 0.0) -> ViaPoint:
        """A :class:`ViaPoint` ``A y_t ~ N(y, cov)`` for a ``(m, 2d)`` map ``A`` of the state."""
        if np.ndim(t) != 0:
            raise ShapeError(f"via-point time must be a scalar, got shape {np.shape(t)}")
        tt = float(_check_time(t, self.duration, "condition"))
        A = as_matrix(A, "via-point map A", cols=2 * self.n_dims)
        m = A.shape[0]
        y = as_vector(np.atleast_1d(y), "via-point value", m)
        C = as_covariance(cov, "via-point cov", m)
        return ViaPoint(tt, A, y, C)

    def condition(self, t: float, y: ArrayLike, cov: ArrayLike = 0.0, dims: Sequence[int] | None = None) -> "ProMP":
        """The ProMP conditioned on ``y_t[dims] ~ N(y, cov)`` (Gaussian conditioning of Eq. 1).

        ``dims`` indexes ``y = [x, ẋ]`` (default: all positions); ``y`` and
        ``cov`` have ``len(dims)`` entries (``cov`` a matrix, a diagonal or a
        scalar times I).  The result is a new ProMP whose mean passes through
        the via-point within ``cov`` and keeps the learned shape elsewhere.
        """
        return self.condition_on([self.via_point(t, y, cov, dims)])

    def condition_on(self, via_points: Sequence[ViaPoint]) -> "ProMP":
        """Condition on several via-points at once (one joint Gaussian update).

        With ``H`` the stacked ``A_k Ψ_{t_k}`` and ``R`` the block-diagonal
        via-point covariances:  ``S = H Σ_w Hᵀ + R``,
        ``μ_w' = μ_w + Σ_w Hᵀ S⁻¹ (y - H μ_w)``, ``Σ_w' = Σ_w - Σ_w Hᵀ S⁻¹ H Σ_w``.
        ``S`` is factored (Cholesky, or an eigenvalue pseudo-inverse if it is
        singular, e.g. a hard via-point where the ProMP has no variance).
        """
        if len(via_points) == 0:
            return self
        H, y, R = stack_via_points(self, via_points)
        Sw = np.asarray(self.cov_w)
        SH = Sw @ H.T
        S = sym(H @ SH + R)
        try:
            L = np.linalg.cholesky(S)
            G = np.linalg.solve(L, SH.T)            # L⁻¹ H Σ_w
            innov = np.linalg.solve(L, y - H @ self.mean_w)
            mean_w = self.mean_w + G.T @ innov
            cov_w = Sw - G.T @ G
        except np.linalg.LinAlgError:
            Sinv = pinv_psd(S, 1e-12)
            mean_w = self.mean_w + SH @ (Sinv @ (y - H @ self.mean_w))
            cov_w = Sw - SH @ Sinv @ SH.T
        # Σ_w - GᵀG is PSD up to round-off (eigenvalues of order -1e-16·scale
        # where a hard via-point removes all variance); every consumer factors
        # it by eigenvalues with a cut-off, so no clipping pass is needed here.
        cov_w = sym(cov_w)
        info = dict(self.info)
        info["conditioned_on"] = list(info.get("conditioned_on", [])) + [
            {"t": vp.t, "A": vp.A.tolist(), "value": vp.value.tolist(), "cov": vp.cov.tolist()} for vp in via_points]
        return ProMP._trusted(self.basis, self.n_dims, self.duration, mean_w, cov_w, info)

    @classmethod
    def _trusted(cls, basis: GaussianBasis, n_dims: int, duration: float, mean_w: np.ndarray,
                 cov_w: np.ndarray, info: dict) -> "ProMP":
        """Build without validation, for results this module computed itself."""
        p = cls.__new__(cls)
        p.basis, p.n_dims, p.duration, p.info = basis, n_dims, duration, info
        p.mean_w, p.cov_w = mean_w, cov_w
        p.mean_w.flags.writeable = False
        p.cov_w.flags.writeable = False
        return p

    # -------------------------------------------------------------- controller
    def controller(self, dt: float, **options) -> ProMPController:
        """The closed-form discrete-time stochastic feedback controller (Eq. 3); see
        :class:`wbc.promp.controller.ProMPController` for ``options``."""
        return ProMPController(self, dt, **options)

    # ------------------------------------------------------------------- files
    def to_entries(self, prefix: str = "promp") -> dict[str, np.ndarray]:
        """The entries ``<prefix>/...`` that store this ProMP in a ``wbc.promp`` file (see :mod:`wbc.promp.io`)."""
        return {
            f"{prefix}/n_basis": np.asarray(self.basis.n_basis, dtype=np.int64),
            f"{prefix}/width": np.asarray(self.basis.width, dtype=np.float64),
            f"{prefix}/n_dims": np.asarray(self.n_dims, dtype=np.int64),
            f"{prefix}/duration": np.asarray(self.duration, dtype=np.float64),
            f"{prefix}/mean_w": np.asarray(self.mean_w, dtype=np.float64),
            f"{prefix}/cov_w": np.asarray(self.cov_w, dtype=np.float64),
            f"{prefix}/info": np.asarray(json.dumps(self.info, sort_keys=True)),
        }

    @classmethod
    def from_entries(cls, archive: npzfile.Archive, prefix: str = "promp") -> "ProMP":
        """The ProMP stored under ``<prefix>/`` in ``archive``, validated like a constructed one;
        every problem is a :class:`~wbc.errors.FileFormatError` naming the file and the entry."""
        n_basis = archive.integer(f"{prefix}/n_basis", minimum=2)
        width = archive.number(f"{prefix}/width", positive=True)
        n_dims = archive.integer(f"{prefix}/n_dims", minimum=1)
        duration = archive.number(f"{prefix}/duration", positive=True)
        nw = n_basis * n_dims
        mean_w = archive.floats(f"{prefix}/mean_w", (nw,))
        cov_w = archive.floats(f"{prefix}/cov_w", (nw, nw))
        info = archive.json(f"{prefix}/info", dict)
        try:
            return cls(GaussianBasis(n_basis, width), n_dims, duration, mean_w, cov_w, info)
        except WbcError as e:
            raise archive.error(f"{prefix}: {e}") from e

    def save(self, path: str | os.PathLike) -> None:
        """Write to ``path``: format ``wbc.promp``, kind ``promp`` (see :mod:`wbc.promp.io`), atomically."""
        npzfile.write(path, npzfile.Header(FORMAT_NAME, FORMAT_VERSION, "promp"), self.to_entries("promp"))

    @classmethod
    def load(cls, path: str | os.PathLike) -> "ProMP":
        """Read a ProMP written by :meth:`save`; every failure is a
        :class:`~wbc.errors.FileFormatError` naming the file and the problem."""
        return cls.from_entries(npzfile.read(path, FORMAT_NAME, FORMAT_VERSION, "promp"), "promp")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ProMP):
            return NotImplemented
        return (self.basis == other.basis and self.n_dims == other.n_dims and self.duration == other.duration
                and np.array_equal(self.mean_w, other.mean_w) and np.array_equal(self.cov_w, other.cov_w))

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (f"ProMP(n_dims={self.n_dims}, n_basis={self.basis.n_basis}, duration={self.duration:.4g} s, "
                f"n_demos={self.info.get('n_demos', '?')})")
