"""Choosing a ProMP's free settings from its training demonstrations alone: held-out likelihood over folds.

A ProMP's basis count ``n`` and the regularisation of its weight covariance
(``shrinkage`` ρ towards a ``shrinkage_target``, the prior ``prior_strength``
κ) are free choices that change what a controller built on it does
(docs/protocol.md).  The rule fixed in advance is the one of model
selection: fit on part of the demonstrations, score the rest by their
likelihood under the fit, and keep the setting with the best mean score.

The score of a held-out demonstration ``Y`` (``T × d`` positions) is the log
density of its positions at ``k`` phases ``z_1 … z_k`` under the ProMP
(Eq. 1–2) plus an observation noise,

    vec(Y_k) ~ N( (I_d ⊗ Φ_k) μ_w,  (I_d ⊗ Φ_k) Σ_w (I_d ⊗ Φ_k)ᵀ + diag(σ²_j) ⊗ I_k ),

``Φ_k`` the ``k × n`` basis at those phases, ``vec`` dimension-major as the
weights are.  The noise ``σ²_j`` is what the basis cannot represent: the mean
squared residual of the *training* demonstrations' least-squares weight fits
per dimension (with a floor of ``(1e-6 s_j)²``, ``s_j`` the dimension's data
scale), so the held-out data set nothing.  Without it the density of a
trajectory would be singular (rank ``Σ_w ≤ d n < d k``).  ``k`` phases evenly
spread over the demonstration's own samples (phase ``(t − t_0)/(t_end −
t_0)``, as :meth:`~wbc.promp.ProMP.fit` maps them): the score is a density of
``d k`` numbers, comparable between settings because every setting is scored
on the same points.

Folds: ``K`` folds, demonstration ``i`` in fold ``i mod K`` (the demonstrations
are exchangeable draws, so the order is as good as any shuffle, and the
folds do not depend on a seed); the default ``K = N`` is leave-one-out.

How :func:`cross_validate` evaluates the density for ``ProMP.fit``'s settings
(the structured form; :func:`log_likelihood` keeps the general one).  The
Gaussian is ``d k``-dimensional, and ``Σ_w`` is ``d n × d n``; neither is
formed.  A training fold's ``m`` weight vectors, centred, are ``X`` (``d n × m``,
``X_j`` its rows of dimension ``j``), ``c = 1/(m − 1 + κ)``, and ``Σ_w`` as
:func:`~wbc.promp.promp.weight_distribution` estimates it is

    Σ_w = D_ρ + a X Xᵀ,   a = (1 − ρ) c,
    D_ρ = blockdiag_j( c κ s_j² I_n + ρ c B_j ),

``B_j = X_j X_jᵀ`` for the target "blocks", its diagonal for "diagonal" (the
target keeps the diagonal blocks of the scatter, the prior is diagonal).  So
``C = D + H Σ_w Hᵀ = C_0 + a (H X)(H X)ᵀ`` with ``C_0`` block-diagonal over the
dimensions, ``C_0j = σ²_j I_k + Φ D_ρj Φᵀ``.  With the thin QR ``Φ = Q R``
(``Q`` ``k × p``, ``p = min(k, n)``) and ``N_j = σ²_j I_p + R D_ρj Rᵀ = P_j P_jᵀ``:

    logdet C_0j = (k − p) log σ²_j + logdet N_j,
    C_0j⁻¹ = (I − Q Qᵀ) / σ²_j + Q N_j⁻¹ Qᵀ,

and the low-rank part by the matrix-determinant lemma and Woodbury, with
``Y_j = √a P_j⁻¹ R X_j`` and ``h_j = P_j⁻¹ Qᵀ r_j`` stacked over ``j``
(``d p × m`` and ``d p``; ``r_j`` the held-out residual from the mean):

    logdet C = Σ_j logdet C_0j + logdet(I_m + YᵀY),
    rᵀ C⁻¹ r = Σ_j ‖r_j − Q Qᵀ r_j‖² / σ²_j + hᵀ (I + Y Yᵀ)⁻¹ h,

the last term through the Cholesky factor of ``I_m + YᵀY`` or of ``I + Y Yᵀ``,
whichever is smaller.  The largest factorisations are ``p × p`` per dimension
and ``min(m, d p)``-sized once, instead of ``d n`` per held-out demonstration;
nothing is inverted that can be singular (``D_ρ`` may be: κ = 0, ρ = 0).
Shared work: per basis, each demonstration's weights and residual and the basis
rows of each distinct phase grid with their QR; per basis and fold, ``X``,
μ_w, the noise and the residuals; the candidates of one basis and the folds of
one shape are stacked into one evaluation.  The held-out demonstrations of a
fold that share a phase grid share ``N_j``, ``Y`` and the factors.  Against
the general form (``(d n)``-sized ``I + Sᵀ Hᵀ D⁻¹ H S``, ``S Sᵀ = Σ_w``) the
scores agree to 1e-9 relative on well-conditioned problems; where the
problem is ill-conditioned (the data in the basis' span, so the noise is at
its floor; a constant dimension; a singular ``Σ_w``) the structured form stays
within 1e-9 of the exact density (rational arithmetic) and the general one
can be off by 1e-3 relative or more (``tests/promp/test_selection.py``).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError, InputError, ShapeError
from ..linalg import psd_sqrt
from .basis import GaussianBasis
from .promp import PriorWarning, ProMP, data_scale, demo_weights, weight_distribution

__all__ = ["Selection", "cross_validate", "log_likelihood", "residual_variance"]

#: Phases at which a held-out demonstration is scored.
N_POINTS = 50
#: Relative floor of the observation noise's standard deviation.
NOISE_FLOOR = 1e-6


def residual_variance(times: Sequence[ArrayLike], demos: Sequence[ArrayLike], basis: GaussianBasis,
                      ridge: float = 1e-8) -> np.ndarray:
    """Per-dimension mean squared residual of the demonstrations' weight fits, ``(d,)`` in units².

    Each demonstration is fitted as :meth:`ProMP.fit` fits it (phase map,
    ``W_i = (ΦᵀΦ + ridge·T_i·I)⁻¹ Φᵀ Y_i``); the residual ``Y_i − Φ W_i`` is
    pooled over all samples of all demonstrations.  Floored at
    ``(NOISE_FLOOR · s_j)²``.
    """
    W, _, stacked = demo_weights(times, demos, basis, ridge)
    d, n = stacked.shape[1], basis.n_basis
    sse, count = np.zeros(d), 0
    for i, (t_i, y_i) in enumerate(zip(times, demos)):
        t_i = np.asarray(t_i, dtype=float)
        y_i = np.asarray(y_i, dtype=float).reshape(t_i.shape[0], -1)
        Phi = basis((t_i - t_i[0]) / (t_i[-1] - t_i[0]), 0)[0]
        r = y_i - Phi @ W[i].reshape(d, n).T
        sse += (r * r).sum(axis=0)
        count += t_i.shape[0]
    floor = (NOISE_FLOOR * data_scale(stacked)) ** 2
    return np.maximum(sse / count, floor)


def _factor(cov: np.ndarray) -> np.ndarray:
    """A factor ``S`` with ``S Sᵀ = cov``: Cholesky, or the principal root where ``cov`` is singular."""
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        return psd_sqrt(cov)


def _score_points(t: np.ndarray, k: int) -> np.ndarray:
    """Indices of ``k`` samples evenly spread over a demonstration of ``len(t)`` samples (all if fewer)."""
    if t.shape[0] <= k:
        return np.arange(t.shape[0])
    return np.unique(np.round(np.linspace(0, t.shape[0] - 1, k)).astype(int))


def _checked(t: ArrayLike, y: ArrayLike, d: int) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` of one demonstration as float arrays ``(T,)``, ``(T, d)``; the error that names what is wrong."""
    tt = np.asarray(t, dtype=float)
    yy = np.asarray(y, dtype=float)
    if yy.ndim == 1:
        yy = yy[:, None]
    if tt.ndim != 1 or yy.ndim != 2 or yy.shape != (tt.shape[0], d):
        raise ShapeError(f"log_likelihood: need t (T,) and y (T, {d}), got {tt.shape} and {yy.shape}")
    if tt.shape[0] < 2 or not (np.diff(tt) > 0).all():
        raise InputError("log_likelihood: t needs at least two strictly increasing samples")
    if not (np.isfinite(tt).all() and np.isfinite(yy).all()):
        raise InputError("log_likelihood: the demonstration holds NaN or inf")
    return tt, yy


def _density(mean_w: np.ndarray, S: np.ndarray, Phi: np.ndarray, y_k: np.ndarray, nv: np.ndarray,
             G: np.ndarray | None = None) -> float:
    """The log density of the module docstring for positions ``y_k`` ``(k, d)`` at phases with basis rows
    ``Phi`` ``(k, n)``, weights ``N(mean_w, S Sᵀ)``, noise ``nv`` ``(d,)``; ``G = Hᵀ D⁻¹ H`` if already built.

    ``C = D + H Σ_w Hᵀ`` with ``D = diag(σ²_j) ⊗ I_k`` and ``H = I_d ⊗ Φ``; the determinant lemma and
    Woodbury give ``logdet C = logdet D + logdet M`` and ``rᵀC⁻¹r = rᵀD⁻¹r − uᵀM⁻¹u``,
    ``M = I + Sᵀ (Hᵀ D⁻¹ H) S``, ``u = Sᵀ Hᵀ D⁻¹ r``: a (d n)-sized factorisation instead of a (d k)-sized
    one, and ``Hᵀ D⁻¹ H = blockdiag_j(ΦᵀΦ / σ²_j)``.
    """
    k, n = Phi.shape
    d = y_k.shape[1]
    r = y_k - Phi @ mean_w.reshape(d, n).T  # (k, d)
    Dinv_r = r / nv  # (k, d)
    if G is None:
        G = np.kron(np.diag(1.0 / nv), Phi.T @ Phi)  # Hᵀ D⁻¹ H
    u = S.T @ (Phi.T @ Dinv_r).T.reshape(-1)
    L = np.linalg.cholesky(np.eye(d * n) + S.T @ G @ S)
    v = np.linalg.solve(L, u)
    quad = float((r * Dinv_r).sum() - v @ v)
    logdet = k * float(np.log(nv).sum()) + 2.0 * float(np.log(np.diag(L)).sum())
    return -0.5 * (quad + logdet + d * k * np.log(2.0 * np.pi))


def log_likelihood(promp: ProMP, t: ArrayLike, y: ArrayLike, noise_var: ArrayLike, n_points: int = N_POINTS) -> float:
    """Log density (nats) of one demonstration's positions under ``promp`` plus observation noise.

    ``t`` ``(T,)`` s, strictly increasing, mapped to the phase ``(t − t_0)/(t_end − t_0)``;
    ``y`` ``(T, d)`` (or ``(T,)`` for ``d = 1``); ``noise_var`` ``(d,)`` or a scalar, the variance
    σ²_j of each dimension's observation noise (> 0).  Scored at ``n_points`` evenly spread samples
    (the module docstring gives the density).
    """
    d = promp.n_dims
    tt, yy = _checked(t, y, d)
    nv = _noise(noise_var, d)
    if int(n_points) < 2:
        raise ConfigError(f"n_points must be >= 2, got {n_points!r}")
    idx = _score_points(tt, int(n_points))
    Phi = promp.basis((tt[idx] - tt[0]) / (tt[-1] - tt[0]), 0)[0]  # (k, n)
    return _density(np.asarray(promp.mean_w), _factor(np.asarray(promp.cov_w)), Phi, yy[idx], nv)


def _noise(noise_var: ArrayLike, d: int) -> np.ndarray:
    nv = np.broadcast_to(np.asarray(noise_var, dtype=float), (d,))
    if not (np.isfinite(nv).all() and (nv > 0).all()):
        raise InputError(f"log_likelihood: noise_var must be finite and > 0 per dimension, got {noise_var!r}")
    return nv


@dataclass(frozen=True)
class Selection:
    """The outcome of :func:`cross_validate`.

    ``best``: the keyword settings with the highest mean held-out score;
    ``scores``: per candidate (in the order given) the mean held-out log
    likelihood per demonstration (nats) and its per-demonstration values;
    ``rule``: one sentence that says how ``best`` was chosen, for reports.
    """

    best: dict[str, Any]
    scores: list[tuple[dict[str, Any], float, np.ndarray]]
    folds: int
    rule: str = field(repr=False)

    @classmethod
    def of(cls, scores: list[tuple[dict[str, Any], float, np.ndarray]], folds: int, n_demos: int,
           n_points: int = N_POINTS) -> "Selection":
        """The selection from ``scores`` (per candidate, in order: settings, mean, per-demonstration scores) of
        ``folds``-fold cross-validation of ``n_demos`` demonstrations: the highest mean, a tie to the earlier."""
        best = max(range(len(scores)), key=lambda j: (scores[j][1], -j))
        rule = (f"highest mean held-out log-likelihood over {folds} folds of {n_demos} demonstrations "
                f"({'leave-one-out' if folds == n_demos else f'{folds}-fold'}), {len(scores)} candidates, "
                f"scored at {n_points} phases with the training folds' residual noise")
        return cls(dict(scores[best][0]), scores, folds, rule)

    def table(self) -> list[dict[str, Any]]:
        """One row per candidate: its settings, ``mean``, ``sem`` (standard error over demonstrations)."""
        rows = []
        for cand, mean, per in self.scores:
            sem = float(per.std(ddof=1) / np.sqrt(per.size)) if per.size > 1 else float("nan")
            rows.append({**cand, "mean": mean, "sem": sem})
        return rows


def cross_validate(times: Sequence[ArrayLike], demos: Sequence[ArrayLike], candidates: Sequence[Mapping[str, Any]],
                   folds: int | None = None, n_points: int = N_POINTS,
                   fit: Callable[..., ProMP] = ProMP.fit) -> Selection:
    """Pick the ProMP settings whose fits give the held-out demonstrations the highest likelihood.

    ``candidates``: keyword sets of ``fit`` (``ProMP.fit``: ``n_basis``,
    ``shrinkage``, ``shrinkage_target``, ``prior_strength``, …).  For each
    candidate and fold, ``fit(train_times, train_demos, **candidate)``, the
    noise of :func:`residual_variance` from the training fold, and
    :func:`log_likelihood` of every held-out demonstration.  The best
    candidate has the highest mean over all ``N`` held-out scores; a tie goes
    to the earlier candidate (list the simpler settings first).
    """
    N = len(demos)
    if len(times) != N:
        raise ShapeError(f"got {len(times)} time arrays but {N} demonstrations")
    if N < 3:
        raise InputError(f"cross-validation needs at least 3 demonstrations (2 to fit, 1 to score), got {N}")
    K = N if folds is None else int(folds)
    if not 2 <= K <= N:
        raise ConfigError(f"folds must be in [2, {N}] for {N} demonstrations, got {folds!r}")
    if not candidates:
        raise InputError("cross_validate: no candidate settings")
    scores = None
    if fit == ProMP.fit and all(set(c) <= _SHARED_KEYS for c in candidates):
        try:
            scores = _shared_scores(times, demos, [dict(c) for c in candidates], K, int(n_points))
        except np.linalg.LinAlgError:  # σ²_j I + R D_ρj Rᵀ not numerically positive definite: the general form
            scores = None
    if scores is None:
        scores = [(dict(c), *_fold_scores(times, demos, dict(c), K, n_points, fit)) for c in candidates]
    return Selection.of(scores, K, N, n_points)


def _folds(N: int, K: int) -> list[tuple[list[int], list[int]]]:
    """``(train, test)`` indices of each fold: demonstration ``i`` in fold ``i mod K``."""
    return [([i for i in range(N) if i % K != f], [i for i in range(N) if i % K == f]) for f in range(K)]


def _fold_scores(times: Sequence[ArrayLike], demos: Sequence[ArrayLike], cand: dict[str, Any], K: int,
                 n_points: int, fit: Callable[..., ProMP]) -> tuple[float, np.ndarray]:
    """One candidate's mean held-out score and its per-demonstration scores, by fitting each fold with ``fit``
    (any fitting function; :func:`_shared_scores` gives the same numbers for ``ProMP.fit`` at a fraction of
    the cost)."""
    N = len(demos)
    per = np.empty(N)
    for train, test in _folds(N, K):
        tr_t, tr_y = [times[i] for i in train], [demos[i] for i in train]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PriorWarning)  # few training demonstrations: expected
            p = fit(tr_t, tr_y, **cand)
        noise = residual_variance(tr_t, tr_y, p.basis, float(cand.get("ridge", 1e-8)))
        for i in test:
            per[i] = log_likelihood(p, times[i], demos[i], noise, n_points)
    return float(per.mean()), per


#: The ``ProMP.fit`` keywords that :func:`_shared_scores` understands (others take the generic path).
_SHARED_KEYS = frozenset({"n_basis", "width", "ridge", "prior_scale", "prior_strength", "shrinkage",
                          "shrinkage_target"})


def _shared_scores(times: Sequence[ArrayLike], demos: Sequence[ArrayLike], candidates: list[dict[str, Any]],
                   K: int, n_points: int) -> list[tuple[dict[str, Any], float, np.ndarray]]:
    """:func:`_fold_scores` of every candidate for ``ProMP.fit``: the same numbers, with the work shared and the
    density in its structured form (:func:`_structured_densities`).

    Shared per basis (``n_basis``, ``width``, ``ridge``) and demonstration, since they depend on neither the
    fold nor the regularisation: the least-squares weights and residual (as
    :func:`~wbc.promp.promp.demo_weights` computes them), and the basis rows at the scored phases with their
    thin QR (one per distinct phase grid: demonstrations sampled alike share it).  Per basis and fold: the
    mean μ_w and the centred weights X, the data scale, the residual noise, every held-out demonstration's
    residual from μ_w.  Per candidate and fold only the block-diagonal part ``D_ρ`` of Σ_w and the scale of
    its low-rank part change; the candidates of one basis are evaluated together in stacked arrays.
    """
    if int(n_points) < 2:
        raise ConfigError(f"n_points must be >= 2, got {n_points!r}")
    N = len(demos)
    first = np.asarray(demos[0], dtype=float)
    d = 1 if first.ndim == 1 else first.shape[1]
    demo_weights(times, demos, GaussianBasis(2), 0.0)  # the checks ProMP.fit makes, with its messages
    data = [_checked(t_i, y_i, d) for t_i, y_i in zip(times, demos)]
    folds = _folds(N, K)
    m_min = min(len(train) for train, _ in folds)
    settings, checked = [], set()
    for c in candidates:
        kw = {"prior_scale": c.get("prior_scale", 0.01), "prior_strength": c.get("prior_strength", 1.0),
              "shrinkage": c.get("shrinkage", 0.0), "shrinkage_target": c.get("shrinkage_target", "blocks")}
        if tuple(kw.values()) not in checked:  # weight_distribution's checks and messages, on a (m_min, d) stand-in
            weight_distribution(np.zeros((m_min, d)), np.ones(d), 1, **kw)
            checked.add(tuple(kw.values()))
        settings.append(kw)
    stacked = {f: np.concatenate([data[i][1] for i in train]) for f, (train, _) in enumerate(folds)}
    scale = {f: data_scale(x) for f, x in stacked.items()}
    idx = [_score_points(t, n_points) for t, _ in data]
    phases = [(t[ix] - t[0]) / (t[-1] - t[0]) for (t, _), ix in zip(data, idx)]
    by_times: dict[bytes, list[int]] = {}
    for i, (t_i, _) in enumerate(data):
        by_times.setdefault(t_i.tobytes(), []).append(i)
    same_times = list(by_times.values())
    grid_of: dict[bytes, int] = {}
    grid = [grid_of.setdefault(z.tobytes(), len(grid_of)) for z in phases]  # demonstration -> its phase grid
    out: list[tuple[dict[str, Any], float, np.ndarray] | None] = [None] * len(candidates)
    groups: dict[tuple, list[int]] = {}
    for j, c in enumerate(candidates):
        key = (int(c.get("n_basis", 15)), float(c.get("width", 1.0)), float(c.get("ridge", 1e-8)))
        groups.setdefault(key, []).append(j)
    for (n, width, ridge), members in groups.items():
        basis = GaussianBasis(n, width)
        W = demo_weights([t for t, _ in data], [y for _, y in data], basis, ridge)[0]  # (N, d n), as ProMP.fit has them
        sse = np.empty((N, d))
        for members_t in same_times:  # the residuals of the demonstrations on one time grid, in one product
            t_g = data[members_t[0]][0]
            Y_g = np.concatenate([data[i][1] for i in members_t], axis=1)  # (T, G d), demonstration-major
            r = Y_g - basis((t_g - t_g[0]) / (t_g[-1] - t_g[0]), 0)[0] @ W[members_t].reshape(-1, n).T
            sse[members_t] = (r * r).sum(axis=0).reshape(len(members_t), d)
        bases = {}  # phase grid -> (Φ_k, Q, R): the basis rows at the scored phases and their thin QR
        for i, g in enumerate(grid):
            if g not in bases:
                Phi_k = basis(phases[i], 0)[0]
                bases[g] = (Phi_k, *np.linalg.qr(Phi_k))
        rho = np.array([settings[j]["shrinkage"] for j in members], dtype=float)
        kappa = np.array([settings[j]["prior_strength"] for j in members], dtype=float)
        pscale = np.array([settings[j]["prior_scale"] for j in members], dtype=float)
        blocks = np.array([settings[j]["shrinkage_target"] == "blocks" for j in members])
        eye = np.eye(n)
        jobs: dict[tuple[int, int, int], list[tuple]] = {}  # (m, k, T) -> the (fold, phase grid) pieces of that shape
        for f, (train, test) in enumerate(folds):
            total, count = np.zeros(d), 0
            for i in train:  # residual_variance's sum, in its order
                total += sse[i]
                count += data[i][0].shape[0]
            nv = np.maximum(total / count, (NOISE_FLOOR * scale[f]) ** 2)
            m = len(train)
            mean_w = W[train].mean(axis=0)
            X = (W[train] - mean_w).T.reshape(d, n, m)  # X_j: dimension j's centred training weights
            XX = X @ X.transpose(0, 2, 1)  # (d, n, n): the diagonal blocks of the scatter
            c = 1.0 / (m - 1 + kappa)  # (C,)
            # D_ρ = c κ Σ_0 + ρ c · (diagonal or diagonal blocks of the scatter), per dimension (C, d, n, n)
            prior_var = (pscale[:, None] * scale[f][None, :]) ** 2  # (C, d): s_j²
            D = (rho * c)[:, None, None, None] * np.where(blocks[:, None, None, None], XX[None], XX[None] * eye)
            D += (c * kappa)[:, None, None, None] * prior_var[:, :, None, None] * eye
            lowrank = (1.0 - rho) * c  # Σ_w = D_ρ + lowrank · X Xᵀ
            by_grid: dict[int, list[int]] = {}
            for i in test:
                by_grid.setdefault(grid[i], []).append(i)
            for g, held in by_grid.items():
                Phi_k, Q, R = bases[g]
                Y_k = np.stack([data[i][1][idx[i]] for i in held], axis=-1)  # (k, d, T)
                resid = Y_k - (Phi_k @ mean_w.reshape(d, n).T)[:, :, None]
                jobs.setdefault((m, Q.shape[0], len(held)), []).append((held, D, lowrank, X, nv, Q, R, resid))
        per = np.empty((len(members), N))
        for pieces in jobs.values():  # the pieces of one shape in stacked evaluations, _BATCH at a time
            for start in range(0, len(pieces), _BATCH):
                batch = pieces[start:start + _BATCH]
                dens = _structured_densities(*(np.stack([piece[a] for piece in batch]) for a in range(1, 8)))
                for held, dj in zip((piece[0] for piece in batch), dens):
                    per[:, held] = dj
        for m_, j in enumerate(members):
            out[j] = (candidates[j], float(per[m_].mean()), per[m_])
    return out  # type: ignore[return-value]


#: Pieces (fold, phase grid) per stacked evaluation: bounds the memory of a large leave-one-out.
_BATCH = 16


def _structured_densities(D: np.ndarray, lowrank: np.ndarray, X: np.ndarray, nv: np.ndarray, Q: np.ndarray,
                          R: np.ndarray, resid: np.ndarray) -> np.ndarray:
    """The log densities (nats) of the module docstring for ``B`` stacked pieces (a fold and a phase grid its
    ``T`` held-out demonstrations share) under ``C`` candidates, ``(B, C, T)``, with Σ_w = D_ρ + a·X Xᵀ
    evaluated block by block (no ``d n``- nor ``d k``-sized matrix is formed).

    Per piece: ``D`` ``(C, d, n, n)``, the diagonal blocks D_ρj of D_ρ (any PSD, singular allowed);
    ``lowrank`` ``(C,)``, a; ``X`` ``(d, n, m)``, the centred training weights per dimension; ``nv`` ``(d,)``,
    σ²_j; ``Q``, ``R``, the thin QR ``Φ = Q R`` of the basis rows at the ``k`` scored phases (``Q`` ``k × p``,
    ``R`` ``p × n``, ``p = min(k, n)``); ``resid`` ``(k, d, T)``, the held-out positions minus ``Φ μ_j``.

    With ``C_0 = D + H D_ρ Hᵀ`` (block-diagonal: ``C_0j = σ²_j I_k + Φ D_ρj Φᵀ``) and ``N_j = σ²_j I_p +
    R D_ρj Rᵀ = P_j P_jᵀ``: ``logdet C_0j = (k − p) log σ²_j + logdet N_j`` and ``C_0j⁻¹ = (I − Q Qᵀ)/σ²_j
    + Q N_j⁻¹ Qᵀ``.  The low-rank part, ``C = C_0 + a (H X)(H X)ᵀ``, by the determinant lemma and
    Woodbury: with ``Y_j = √a P_j⁻¹ R X_j`` and ``h_j = P_j⁻¹ Qᵀ r_j`` stacked over j (``d p × m``, ``d p``),
    ``logdet C = Σ_j logdet C_0j + logdet(I_m + YᵀY)`` and ``rᵀ C⁻¹ r = Σ_j ‖r_j − Q Qᵀ r_j‖² / σ²_j +
    hᵀ (I + Y Yᵀ)⁻¹ h``; the last term as ``‖h‖² − ‖L⁻¹ Yᵀ h‖²`` (``I_m + YᵀY = L Lᵀ``) or ``‖L'⁻¹ h‖²``
    (``I + Y Yᵀ = L' L'ᵀ``), whichever matrix is smaller.
    """
    B, C, d, n, _ = D.shape
    k, p = Q.shape[1:]
    T = resid.shape[-1]
    m = X.shape[-1]
    Rb = R[:, None, None]  # (B, 1, 1, p, n)
    P = np.linalg.cholesky(Rb @ D @ Rb.swapaxes(-1, -2) + nv[:, None, :, None, None] * np.eye(p))  # (B, C, d, p, p)
    Qr = np.einsum("bkp,bkdt->bdpt", Q, resid)  # (B, d, p, T)
    perp = resid - np.einsum("bkp,bdpt->bkdt", Q, Qr)
    quad = np.einsum("bkdt,bkdt,bd->bt", perp, perp, 1.0 / nv)[:, None, :]  # (B, 1, T)
    logdet = ((k - p) * np.log(nv).sum(axis=1))[:, None] + 2.0 * np.log(
        np.diagonal(P, axis1=-2, axis2=-1)).sum(axis=(2, 3))  # (B, C)
    RX = (R[:, None] @ X)[:, None] * np.sqrt(lowrank)[:, :, None, None, None]  # (B, C, d, p, m)
    V = np.linalg.solve(P, np.concatenate([RX, np.broadcast_to(Qr[:, None], (B, C, d, p, T))], axis=-1))
    Y, h = V[..., :m].reshape(B, C, d * p, m), V[..., m:].reshape(B, C, d * p, T)
    Yt = Y.swapaxes(-1, -2)
    if m <= d * p:
        L = np.linalg.cholesky(np.eye(m) + Yt @ Y)
        w = np.linalg.solve(L, Yt @ h)
        quad = quad + (h * h).sum(axis=-2) - (w * w).sum(axis=-2)
    else:
        L = np.linalg.cholesky(np.eye(d * p) + Y @ Yt)
        w = np.linalg.solve(L, h)
        quad = quad + (w * w).sum(axis=-2)
    logdet = logdet + 2.0 * np.log(np.diagonal(L, axis1=-2, axis2=-1)).sum(axis=-1)
    return -0.5 * (quad + logdet[:, :, None] + d * k * np.log(2.0 * np.pi))
