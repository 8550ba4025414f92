"""Random problems shared by the solver tests."""

from __future__ import annotations

import numpy as np

from wbc import Gaussian, SoftConstraint


def random_spd(rng: np.random.Generator, n: int, eig_lo: float = 0.1, eig_hi: float = 10.0) -> np.ndarray:
    """A symmetric positive-definite matrix with eigenvalues log-uniform in [eig_lo, eig_hi]."""
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    w = np.exp(rng.uniform(np.log(eig_lo), np.log(eig_hi), n))
    C = (Q * w) @ Q.T
    return 0.5 * (C + C.T)


def random_problem(
    rng: np.random.Generator,
    n: int,
    rows: list[int],
    hard: list[bool] | None = None,
    eig: tuple[float, float] = (0.1, 10.0),
    rank_deficient: list[bool] | None = None,
) -> tuple[Gaussian, list[SoftConstraint]]:
    """A prior over n joints and one constraint per entry of ``rows``."""
    prior = Gaussian(rng.standard_normal(n), random_spd(rng, n, *eig))
    cs = []
    for i, m in enumerate(rows):
        A = rng.standard_normal((m, n))
        if rank_deficient and rank_deficient[i] and m > 1:
            A[-1] = A[0] * 0.5  # a dependent row
        cov = np.zeros((m, m)) if hard and hard[i] else random_spd(rng, m, *eig)
        cs.append(SoftConstraint(A, rng.standard_normal(m), cov, name=f"t{i}"))
    return prior, cs


def information_form(prior: Gaussian, constraints: list[SoftConstraint]) -> tuple[np.ndarray, np.ndarray]:
    """Single-step Gaussian conditioning on all (soft, PD) tasks at once, in information form.

    Σ = (Σq⁻¹ + Σ Aᵢᵀ Σxᵢ⁻¹ Aᵢ)⁻¹,  μ = Σ (Σq⁻¹ μq + Σ Aᵢᵀ Σxᵢ⁻¹ bᵢ) — an
    independent formula, not the code under test.
    """
    P = np.linalg.inv(prior.cov)
    eta = P @ prior.mean
    for c in constraints:
        Wi = np.linalg.inv(c.cov)
        P = P + c.A.T @ Wi @ c.A
        eta = eta + c.A.T @ Wi @ c.b
    cov = np.linalg.inv(P)
    return cov @ eta, cov


def min_eig_rel(C: np.ndarray) -> float:
    """Smallest eigenvalue relative to the largest magnitude (PSD check)."""
    w = np.linalg.eigvalsh(0.5 * (C + C.T))
    return float(w[0] / max(abs(w).max(), 1e-300))
