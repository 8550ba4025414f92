"""Pieces the experiments share: ProMP controllers from demonstrations, rollouts with what they record."""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import robots
from wbc.controller import ControlStep, WholeBodyController
from wbc.errors import WbcError
from wbc.loop import Observer, RolloutResult, run
from wbc.promp import PriorWarning, ProMP
from wbc.promp.robust import RobustController


def fit_promp(times: Sequence[np.ndarray], values: Sequence[np.ndarray], n_basis: int,
              shrinkage: float = 0.0, target: str = "diagonal") -> ProMP:
    """``ProMP.fit`` with ``shrinkage`` of Σ_w towards ``target`` (see ``ProMP.fit``).

    The experiments were designed with the diagonal target (the default
    here); ``tracking`` uses the per-dimension blocks, and
    ``library-adaptation`` reports the other target as an ablation.

    The prior warning for few demonstrations is expected in sweeps and kept quiet here.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PriorWarning)
        return ProMP.fit(times, values, n_basis=n_basis, shrinkage=shrinkage, shrinkage_target=target)


def robust_gains(duration: float, fraction: float = 0.1) -> tuple[float, float]:
    """``K^SC`` of Eq. 12 from the movement's time scale: a critically damped return
    to the demonstrated mean with time constant ``fraction × duration``
    (``ω = 1 / (fraction T)``, ``K^SC = [ω² I, 2ω I]``); 5 rad/s for a 2 s movement."""
    w = 1.0 / (fraction * duration)
    return w * w, 2.0 * w


def policy(promp: ProMP, dt: float, robust: bool, K_sc: tuple[float, float] | None = None) -> Any:
    """The ProMP's discrete-time controller, wrapped in robust tracking (Eq. 10–12) if asked.

    ``K_sc`` defaults to :func:`robust_gains` of the primitive's duration.
    """
    ctrl = promp.controller(dt)
    if not robust:
        return ctrl
    return RobustController(ctrl, K_sc=tuple(K_sc) if K_sc is not None else robust_gains(promp.duration))


@dataclass
class Rollout:
    """The outcome of one closed-loop run."""

    ok: bool
    reason: str
    t: np.ndarray
    q: np.ndarray
    frames: dict[str, np.ndarray]          # frame → (T, 3) positions
    min_distance: float = float("inf")     # to the obstacle, m (inf without one)
    extra: dict[str, Any] = field(default_factory=dict)


class FramePath(Observer):
    """Every ``every``-th state of a run and its last one: times (s), configurations and frame positions (m)."""

    def __init__(self, robot: Any, frames: Sequence[str], every: int):
        self.robot, self.frames, self.every = robot, tuple(frames), int(every)
        self.t: list[float] = []
        self.q: list[np.ndarray] = []
        self.paths: dict[str, list[np.ndarray]] = {f: [] for f in self.frames}
        self._last: tuple[int, float, np.ndarray] | None = None

    def _record(self, t: float, q: np.ndarray) -> None:
        self.t.append(t)
        self.q.append(q.copy())
        for f in self.frames:
            self.paths[f].append(self.robot.frame_position(q, f))

    def state(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        self._last = (k, t, q)
        if k % self.every == 0:
            self._record(t, q)

    def end(self, rollout: RolloutResult) -> None:
        if self._last is not None and self._last[0] % self.every:
            self._record(self._last[1], self._last[2])


class ClosestApproach(Observer):
    """The smallest signed robot–obstacle distance (m) over every state of a run, the first and the last
    included (inf if nothing came within ``max_distance``).

    Each state asks the plant only for pairs closer than the smallest distance so far (at least 0 m, at most
    ``max_distance``): a pair farther away cannot lower the minimum, so the result is the same as asking up to
    ``max_distance`` every time, at a third of the cost once the robot has come close (checked to the bit on
    library-adaptation's runs)."""

    def __init__(self, plant: robots.Plant, obstacle: int, max_distance: float = 0.5):
        self.plant, self.obstacle, self.max_distance = plant, obstacle, max_distance
        self.min_distance = float("inf")

    def state(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        bound = min(self.min_distance, self.max_distance)
        d = self.plant.min_distance(self.obstacle, max_distance=bound if bound > 0.0 else 0.0)
        if d < self.min_distance:
            self.min_distance = d


class Probe(Observer):
    """Calls ``probe(t, step)`` at every ``every``-th control step."""

    def __init__(self, probe: Callable[[float, ControlStep], None], every: int = 1):
        self.probe, self.every = probe, int(every)

    def step(self, k: int, step: ControlStep, q: np.ndarray, qd: np.ndarray) -> None:
        if k % self.every == 0:
            self.probe(step.t, step)


def robot_limits(settings: Any) -> str | None:
    """The controller's ``limits`` for an experiment's settings: the robot's own ("robot"), or None (off)."""
    return "robot" if settings.limits else None


def reproduce(controller: WholeBodyController, plant: str, dt: float, q0: np.ndarray, duration: float,
              frames: Sequence[str], *, every: int, qd0: np.ndarray | None = None,
              obstacle: tuple[Sequence[float], float] | None = None,
              probe: Callable[[float, ControlStep], None] | None = None, probe_every: int | None = None) -> Rollout:
    """Run ``controller`` from ``(q0, qd0)`` (default at rest) for ``duration`` s on a new plant of kind ``plant``
    (:func:`make_plant`) at ``dt`` s, through :func:`wbc.loop.run`; the plant is closed afterwards.

    Recorded: ``frames`` at every ``every``-th state and the last (:class:`FramePath`); with ``obstacle =
    (centre, radius)``, a sphere in the plant and the smallest distance to it over every state
    (:class:`ClosestApproach`; a collision is judged over the whole trajectory); ``probe(t, step)`` at every
    ``probe_every``-th control step (default ``every``).  A fault stops the run with its reason
    (:mod:`wbc.loop`); what was recorded is kept.
    """
    robot = controller.robot
    path = FramePath(robot, frames, every)
    observers: list[Observer] = []
    with make_plant(robot, plant, dt) as p:
        closest = ClosestApproach(p, p.add_sphere(*obstacle)) if obstacle is not None else None
        if closest is not None:
            observers.append(closest)
        observers.append(path)
        if probe is not None:
            observers.append(Probe(probe, every if probe_every is None else probe_every))
        r = run(controller, p, q0, qd0, duration, mode=plant_mode(plant), observers=observers)
    return Rollout(r.ok, r.reason, np.asarray(path.t), np.asarray(path.q),
                   {f: np.asarray(x) for f, x in path.paths.items()},
                   closest.min_distance if closest is not None else float("inf"))


def make_plant(robot: Any, kind: str, dt: float) -> robots.Plant:
    """A new plant: ``"bullet"`` (pybullet under torque control) or ``"kinematic"`` (exact integration of q̈)."""
    if kind == "bullet":
        return robots.BulletPlant(robot, dt=dt)
    if kind == "kinematic":
        return robots.KinematicPlant(robot, dt=dt)
    raise WbcError(f"unknown plant {kind!r}; valid: bullet, kinematic")


def plant_mode(kind: str) -> str:
    """What the loop sends to a plant of this kind: torques to pybullet, accelerations to the kinematic plant."""
    return "torque" if kind == "bullet" else "acceleration"


def settings_key(settings: Any, keys: Sequence[str]) -> tuple:
    """``((key, value), ...)`` of the settings ``keys``: a cache key of what a model is built from."""
    return tuple((k, getattr(settings, k)) for k in keys)


#: the two-sided 95 % quantile of the standard normal
Z95 = 1.959963984540054


def wilson(k: int, n: int, z: float = Z95) -> list[float] | None:
    """The Wilson score interval of a proportion ``k / n`` (None for n = 0)."""
    if n == 0:
        return None
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z / den * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    # 0 of n and n of n have their end exactly at 0 and 1 (the rounding gave 3e-17 for 0 of 7 and
    # 0.9999999999999999 for 30 of 30, and a claim "> 0" held for 0 of 7)
    return [0.0 if k == 0 else max(0.0, centre - half), 1.0 if k == n else min(1.0, centre + half)]


def t_interval(values: Sequence[float]) -> dict[str, Any]:
    """``{"mean", "ci95", "n"}``: the mean and its 95 % Student-t interval (None for fewer than 2 values)."""
    from scipy.stats import t as student

    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    n = int(a.size)
    if n == 0:
        return {"mean": None, "ci95": None, "n": 0}
    m = float(a.mean())
    if n < 2:
        return {"mean": m, "ci95": None, "n": n}
    half = float(student.ppf(0.975, n - 1) * a.std(ddof=1) / math.sqrt(n))
    return {"mean": m, "ci95": [m - half, m + half], "n": n}


#: Rule P3 (docs/protocol.md): bootstrap resamples and the bootstrap's own seed.
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 20261217


def hierarchical_bootstrap(groups: Sequence[Sequence[float]], *, resamples: int = BOOTSTRAP_RESAMPLES,
                           seed: int = BOOTSTRAP_SEED, level: float = 0.95, rate: bool = False) -> dict[str, Any]:
    """Rule P3's interval of a mean over reproductions nested in demonstration seeds: ``{"mean", "ci95", "n",
    "groups"}``.

    ``groups[g]`` holds the reproductions of seed ``g`` (non-finite values dropped; empty groups ignored).
    Each of ``resamples`` bootstrap draws picks ``G`` seeds with replacement and, within each picked seed,
    its reproductions with replacement; the statistic is the mean of the pooled draw; ``ci95`` is the
    percentile interval at ``level``.  With one seed it is the ordinary bootstrap over reproductions.
    ``mean`` is the pooled mean of all reproductions, ``n`` their number.  ``rate=True`` (declared by the
    caller: figures in [0, 1], a success or a fraction of time): when every reproduction is equal (a
    degenerate bootstrap) :func:`constant_in_unit_interval` instead — for all 0 or all 1 the Wilson interval
    of the pooled count, as P3 says.  Otherwise the values are not a rate whatever they are (a paired
    difference, a distance that is 0 everywhere): constant data is ``[x, x]``, and a single value has no
    interval (``ci95`` None: "not distinguishable" as a difference), where ``[x, x]`` took one reproduction
    for a certainty.
    """
    gs = [np.asarray([v for v in g if v is not None and math.isfinite(float(v))], dtype=float) for g in groups]
    gs = [g for g in gs if g.size]
    if not gs:
        return {"mean": None, "ci95": None, "n": 0, "groups": 0}
    if not (0.0 < level < 1.0):
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    pooled = np.concatenate(gs)
    n, mean = int(pooled.size), float(pooled.mean())
    if np.all(pooled == pooled[0]):
        x = float(pooled[0])
        if rate:
            ci = constant_in_unit_interval(x, n)
        else:  # one value says nothing of its spread: no interval, as t_interval gives none
            ci = [x, x] if n > 1 else None
        return {"mean": mean, "ci95": ci, "n": n, "groups": len(gs)}
    rng = np.random.default_rng(seed)
    G = len(gs)
    picks = rng.integers(0, G, size=(resamples, G))
    sums = np.zeros(resamples)
    counts = np.zeros(resamples)
    for g, values in enumerate(gs):
        times = (picks == g).sum(axis=1)  # how often seed g was drawn in each resample
        for k in range(1, int(times.max()) + 1 if times.size else 1):
            rows = np.nonzero(times >= k)[0]  # the resamples that draw seed g a k-th time
            idx = rng.integers(0, values.size, size=(rows.size, values.size))
            sums[rows] += values[idx].sum(axis=1)
            counts[rows] += values.size
    stats = sums / counts
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(stats, [alpha, 1.0 - alpha])
    return {"mean": mean, "ci95": [float(lo), float(hi)], "n": n, "groups": G}


def constant_in_unit_interval(x: float, n: int) -> list[float]:
    """The interval of the mean of a figure in [0, 1] whose ``n`` reproductions all gave ``x``: for ``x`` 0 or 1
    the Wilson interval of "0 of n" or "n of n"; otherwise ``[x − u x, x + u (1 − x)]``, ``u`` the Wilson upper
    bound for 0 of ``n`` — a reproduction unlike the ``n`` seen has probability at most ``u`` and can lie
    anywhere in [0, 1] (the same bound for 0 and 1, whose Wilson limits are ``u`` and ``1 − u``).  The ``n``
    reproductions are taken as independent, whatever seeds they come from, as the Wilson interval of a pooled
    rate takes them; and the bound holds only while every reproduction is the same: one that differs, however
    little, hands the figure back to the bootstrap, whose interval is then much narrower (30 × 1.0 gives
    [0.886, 1], 29 × 1.0 and one 0.99 [0.999, 1]): with so few distinct values neither is exact."""
    if x in (0.0, 1.0):
        return wilson(int(x) * n, n)
    u = wilson(0, n)[1]
    return [x - u * x, x + u * (1.0 - x)]


def paired_difference(a: Sequence[Sequence[float]], b: Sequence[Sequence[float]], *, rate: bool = False,
                      **kw: Any) -> dict[str, Any]:
    """Rule P3's paired comparison: :func:`hierarchical_bootstrap` of ``a − b`` reproduction by reproduction
    (the same seeds, the same goals, in the same order), plus ``"median"`` of the differences and ``"verdict"``: ``"larger"`` / ``"smaller"``
    where the interval excludes zero, ``"not distinguishable"`` otherwise (:func:`verdict`); ``"samples"``: the
    differences, in order (non-finite ones as None), so that :func:`comparisons.seeds.aggregate` pools a paired
    difference across seeds as it pools a :func:`headline` figure, and gives its verdict again.

    ``rate``: the figures lie in [0, 1] (a success rate, a fraction of time in a band), as the result records.
    When every difference is the same ``x`` the bootstrap is degenerate: a difference of figures in [0, 1]
    gets :func:`degenerate_difference`, any other the point ``[x, x]`` (two controllers that did the same thing
    everywhere), or no interval for a single reproduction."""
    if len(a) != len(b) or any(len(x) != len(y) for x, y in zip(a, b)):
        raise ValueError("paired_difference: a and b must hold the same seeds and reproductions")
    diff = [[float(x) - float(y) for x, y in zip(ga, gb)] for ga, gb in zip(a, b)]
    out = hierarchical_bootstrap(diff, rate=False, **kw)
    flat = [d for g in diff for d in g if math.isfinite(d)]
    out["rate"] = bool(rate)
    if rate:
        out["ci95"] = degenerate_difference(flat) or out["ci95"]
    out["median"] = float(np.median(flat)) if flat else None
    out["verdict"] = verdict(out["ci95"])
    out["samples"] = [d if math.isfinite(d) else None for g in diff for d in g]  # pooled across --seeds
    return out


def degenerate_difference(diffs: Sequence[float]) -> list[float] | None:
    """The interval of a paired difference of figures in [0, 1] whose ``n`` finite values are all the same
    ``x`` (None otherwise, or for none), with ``u`` the Wilson upper bound for 0 of ``n``: ``x = 0`` (every
    pair alike) gives ``[−u, u]``, since ``|E[A − B]| ≤ P(A ≠ B) ≤ u``; ``x = 1`` (every pair (1, 0)) gives ``[1 − 2u, 1]``, since
    ``P((A, B) ≠ (1, 0)) ≤ u`` and ``E[A − B] ≥ (1 − u) − u``; ``x = −1`` the mirror; in general
    ``x ± u (1 + |x|)`` within [−1, 1] (``|E[D] − x| ≤ P(D ≠ x) · max |D − x|``).  The ``n`` pairs are taken
    as independent, as the Wilson interval of a pooled headline rate takes its reproductions."""
    if not diffs or any(d != diffs[0] for d in diffs):
        return None
    x = float(diffs[0])
    w = wilson(0, len(diffs))[1] * (1.0 + abs(x))
    return [max(-1.0, x - w), min(1.0, x + w)]


def verdict(ci: Sequence[float] | None) -> str:
    """Rule P3's reading of a difference's 95 % interval: ``"larger"`` / ``"smaller"`` where it excludes zero,
    ``"not distinguishable"`` otherwise (or without an interval)."""
    return ("not distinguishable" if ci is None or ci[0] <= 0.0 <= ci[1]
            else "larger" if ci[0] > 0.0 else "smaller")


def headline(values: Sequence[float], *, rate: bool = False) -> dict[str, Any]:
    """Rule P3's form of one seed's headline figure: ``{"mean", "std", "ci95", "n", "rate", "samples"}``.

    ``samples`` are the reproductions' own values, in trial order (non-finite values kept there as None,
    left out of the statistics), so that :func:`comparisons.seeds.aggregate` can pool the seeds by
    :func:`hierarchical_bootstrap` and a paired difference can be formed later; ``ci95`` is the bootstrap
    over this seed's reproductions alone (one group; the Wilson interval for a rate that is all 0 or all 1).
    ``rate=True``: the figure lies in [0, 1] (a success, 0 or 1; a fraction of time), checked, anything else
    refused; ``"rate"`` records it, so that the seeds are pooled as the same kind of figure.  Only such a
    figure gets the bound of :func:`constant_in_unit_interval` when it is constant: a distance that is 0 cm
    in every reproduction is ``[0, 0]``, not "0 of n" in cm.
    """
    vals = [None if v is None or not math.isfinite(float(v)) else float(v) for v in values]
    finite = [v for v in vals if v is not None]
    if rate and any(not 0.0 <= v <= 1.0 for v in finite):
        raise ValueError(f"headline(rate=True): a rate or a fraction lies in [0, 1], got "
                         f"{sorted(v for v in set(finite) if not 0.0 <= v <= 1.0)}")
    boot = hierarchical_bootstrap([finite], rate=rate)
    std = float(np.std(finite)) if finite else None
    return {"mean": boot["mean"], "std": std, "ci95": boot["ci95"], "n": boot["n"], "rate": bool(rate),
            "samples": vals}


def is_headline(x: Any) -> bool:
    """Whether ``x`` is a :func:`headline` figure (a summary that carries its reproductions)."""
    return isinstance(x, Mapping) and "samples" in x and "mean" in x and isinstance(x["samples"], (list, tuple))

