"""Sim-to-real gap diagnosis: measure the gap, locate it, attribute it, check on held-out data.

1. **Gap.** Every measured condition is simulated on Monte Carlo leg variants. The real
   robot is one such variant for *all* its conditions, so leg variation moves its speeds
   together: the residual covariance is the measurement variance plus the variants'
   covariance across conditions (not just their spread), and the chi-square
   ``r^T C^-1 r`` says whether the gap is significant at all. Treating the conditions as
   independent instead calls a robot with slightly stiffer legs a gap. That omnibus test
   spreads its power over every direction; beside it, the likelihood-ratio test of the
   library's best-fitting effect against the robot's own legs (the nominal robot, or it
   with its overall gain fitted; Bonferroni over the library) finds a gap of an effect's
   shape that the leg spread hides from it (:func:`_directed_test`).
2. **Where.** The squared residual is split by region of each swept variable (thirds of
   its range, or surfaces), each with its share of the total.
3. **Which effect.** Each candidate effect is fitted (bounded grid and coordinate search)
   on part of the conditions and judged on conditions held out *by whole regions* (the
   upper and lower thirds of each swept variable in turn), so the test is extrapolation.
   A held-out region is judged on the residual its training conditions do not predict
   through the residual covariance (:class:`_HeldOut`): the robot's own legs are not
   counted against an effect. Candidates are ranked by held-out gap shrink (1 - the RMS of
   that residual with the effect over without) minus a penalty per parameter.
   The real robot is one leg draw whose mean gain is off the nominal; an effect with a
   stall boundary (adhesion) moves with it. The best-fitting effect (chi-square on all
   conditions) is refitted with the robot's overall gain as a nuisance
   (:class:`~microwalk_ros.studies.effects.RobotGain`), and the gain alone, and the legs'
   mean stiffness alone (:class:`~microwalk_ros.studies.effects.RobotStiffness`), are
   judged as nulls: no effect is named where one of them does better by ``null_margin`` (a
   tether and a weaker robot look alike, so a null cannot be required to lose).
4. **Pairs.** When the best effect alone still leaves a significant gap (chi-square on
   all conditions), the best is fitted together with each of the next three (warm-started
   from their single fits); a pair enters the ranking only if it shrinks the held-out gap
   clearly more (``pair_margin``) than either alone.
5. **Verdict.** ``none`` without a significant gap; else the best-ranked effect (or pair)
   that passes every rule of :func:`_refusal` (held-out shrink >= ``min_shrink``, a fit on
   all conditions better than the robot alone and not itself far outside what a gap-free
   robot scores (``misfit_alpha``), no null of the robot's own legs ``null_margin`` better, and the
   yardstick beaten: :func:`_yardstick`, a Gaussian-process discrepancy judged on the same
   regions); ``unexplained`` otherwise, with where the gap lies: nothing is invented.

The measured spreads are pooled with the set's typical one (:func:`_spreads`), the leg
variants are as many as the gap's chi-square needs to settle (:data:`MC_STEPS`), and the
gap's chi-square is judged against the scores of gap-free robots built from them
(:func:`_null_distribution`).

Fitted parameters come with a likelihood-ratio interval from the search's evaluations; a
parameter whose interval spans most of its bounds is reported as not identifiable.

The gap is measured at each drive's converged time step (``fast_steps``:
:meth:`~microwalk_ros.io.config.RobotConfig.fast_step_s`), its speeds averaged over
``duration_s - transient_s``. The fits, nine tenths of the work, run at ``fit_step_factor``
times that step and average over ``fit_average_s`` after the same transient, each speed
corrected by the nominal robot's difference between the two numerics at the same condition
(the discretisation error and the short window's phase of a slow beat depend on the drive,
hardly on the effect). Where that correction is not small against the measurement spread
the fits fall back to the gap's numerics.

The fits of steps 3-4 are independent of one another within a step: a ``runner`` (a
:mod:`~microwalk_ros.studies.executor`) runs each step's fits side by side, on a Dask
cluster say; by default they run one after another in this process, each simulating its
conditions on every core. The report is the same either way (the runs are deterministic).
"""

from __future__ import annotations

import itertools
import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular
from scipy.stats import chi2 as chi2_dist

from ..io.config import load_robot
from ..studies.conditions import batch_speeds, unresolved, variants
from ..studies.effects import BUILTIN, Combination, Effect, RobotGain, RobotStiffness
from ..studies.executor import DaskExecutor, LocalExecutor
from ..studies.experiment import Numerics, time_step
from . import traces
from .measurements import MeasurementError, MeasurementSet

REPORT_FORMAT = "microwalk-diagnosis/1"
AMPLITUDE_RATIO = 1.15  # the amplitude table's level spacing (speeds between levels interpolated)
DENSE_POINTS = {1: 41, 2: 21, 3: 12}  # points per axis of the interpolated grid, by dimension
SURROGATE_STARTS = 2  # distinct grid points (chi-square within LIKELIHOOD_RATIO_95 of the best) simulated
LIKELIHOOD_RATIO_95 = 3.84  # chi-square rise that rejects one parameter's value at 95 %
NUMERIC_VARIABLES = ("frequency_hz", "amplitude_v", "payload_ratio")
MC_STEPS = (12, 24, 48)  # leg variant counts tried in turn until the gap's chi-square settles
MC_SETTLED = 0.1  # relative change of the chi-square (plus one) below which more variants are not drawn
CARRYING_SIGMAS = 2.0  # a condition carries speed when its measured speed is this many spreads from zero


@dataclass(frozen=True)
class DiagnosisSettings:
    mc: int | None = None  # Monte Carlo leg variants for the gap (None: chosen from the data, see MC_STEPS)
    seed: int = 0
    duration_s: float = 1.5
    transient_s: float = 0.4
    alpha: float = 0.01  # significance of the gap
    min_shrink: float = 0.3  # held-out shrink an effect must reach to be named
    param_penalty: float = 0.05  # score = shrink - penalty x parameters
    default_rel_std: float = 0.10  # measurement spread when the set gives none
    floor_mm_s: float = 0.05  # spread floor (video tracking resolution)
    rel_floor: float = 0.03  # no condition's spread below this share of its speed (a few trials can agree by chance)
    spread_prior_trials: float = 4.0  # weight, in trials, of the set's typical relative spread against a row's own
    default_trials: int = 3  # trials behind a row's spread when the set does not say
    # a pair is named only if it shrinks this much more than either alone: between what a pair
    # fitted to one hidden effect gains and what a hidden pair gains
    pair_margin: float = 0.1
    pair_partners: int = 3  # the best effect is paired with this many of the next ones (of eight)
    fast_steps: bool = True  # each drive's converged step (RobotConfig.fast_step_s); False: the config's time_step
    # fits run at this multiple of the gap's time step (a coarser step gains little: contact events cost most)
    fit_step_factor: float = 1.0
    fit_average_s: float | None = 0.6  # fits average the speed this long after the transient (None: as the gap)
    max_step_correction: float = 0.5  # RMS numerics correction / spread above which fits use the gap's numerics
    calibrate_top: int = 1  # effects (best fit on all conditions first) refitted with the robot's gain as nuisance
    robot_nulls: bool = True  # judge the robot's own leg draw (its gain, its legs' mean stiffness) as nulls
    gain_sigmas: float = 3.0  # the nulls' bounds: this many spreads of the legs' mean gain and stiffness
    null_margin: float = 0.05  # no verdict if a null alone shrinks the held-out gap this much more than the best
    yardstick_margin: float = 0.0  # a named effect must shrink the held-out gap more than the yardstick by this much
    # no effect is named whose fit on all conditions leaves a chi-square a gap-free robot scores
    # this rarely: it explains part of the gap, not the gap. Far below alpha: the null's far tail
    # is an approximation, and a library form near a real mechanism's leaves some misfit on
    # precise data (chosen on the other-form benchmark's seeds 1 and 3: a chassis mode's pair
    # at p = 3e-9 predicts the withheld conditions 59 % better; a slippery surface's best, p < 1e-11)
    misfit_alpha: float = 1e-10
    cache: bool = False  # read and keep every simulated speed in the result cache (studies.cache)

    def __post_init__(self) -> None:
        if self.fit_average_s is not None and not self.fit_average_s > 0.0:
            raise ValueError(f"fit_average_s must be > 0 s or None, got {self.fit_average_s}")
        if self.mc is not None and self.mc < 2:
            raise ValueError(f"mc must be >= 2 leg variants or None (chosen from the data), got {self.mc}")


@dataclass
class EffectResult:
    name: str
    spec: str
    params: dict
    intervals: dict
    identifiable: dict
    heldout_rmse_before_mm_s: float
    heldout_rmse_after_mm_s: float
    heldout_shrink: float
    score: float
    n_params: int
    fold_shrinks: list = field(default_factory=list)
    fit_chi2: float = 0.0  # of the fit on all conditions
    nuisance: dict = field(default_factory=dict)  # {"robot_gain_scale": s} when fitted beside it


def _folds(mset: MeasurementSet, carrying: np.ndarray | None = None) -> list[tuple[str, np.ndarray]]:
    """Held-out regions: the upper and the lower third of each variable with >= 3 levels.

    With ``carrying`` (the conditions whose measured speed stands out of its spread) a
    region is kept only if it holds one of them and its training half three: a region
    whose training conditions all stand still says nothing about an effect. If no region
    qualifies, all are kept.
    """
    out = []
    n = len(mset.rows)
    for var in NUMERIC_VARIABLES:
        vals = np.array([getattr(r.condition, var) for r in mset.rows])
        levels = np.unique(vals)
        if len(levels) < 3:
            continue
        k = max(1, len(levels) // 3)
        for label, region in ((f"{var} >= {levels[-k]:g}", levels[-k:]), (f"{var} <= {levels[k - 1]:g}", levels[:k])):
            mask = np.isin(vals, region)
            if 1 <= mask.sum() <= n - 3:
                out.append((label, mask))
    if carrying is not None:
        informative = [(label, m) for label, m in out if (carrying & m).any() and (carrying & ~m).sum() >= 3]
        out = informative or out
    return out


def _where(mset: MeasurementSet, resid: np.ndarray) -> list[dict]:
    total = float(np.sum(resid**2)) or 1.0
    out = []
    for var in NUMERIC_VARIABLES + ("surface",):
        vals = [getattr(r.condition, var) for r in mset.rows]
        levels = sorted(set(vals))
        if len(levels) < 2:
            continue
        if var == "surface":
            groups = [(f"surface = {lv}", np.array([v == lv for v in vals])) for lv in levels]
        else:
            arr = np.array(vals)
            edges = np.quantile(arr, [1 / 3, 2 / 3])
            groups = [
                (f"{var} < {edges[0]:g}", arr < edges[0]),
                (f"{edges[0]:g} <= {var} <= {edges[1]:g}", (arr >= edges[0]) & (arr <= edges[1])),
                (f"{var} > {edges[1]:g}", arr > edges[1]),
            ]
        for label, mask in groups:
            if mask.any():
                out.append(
                    {
                        "variable": var,
                        "region": label,
                        "conditions": int(mask.sum()),
                        "share": float(np.sum(resid[mask] ** 2) / total),
                        "mean_residual_mm_s": float(np.mean(resid[mask])),
                    }
                )
    out.sort(key=lambda d: -d["share"] / max(d["conditions"], 1))
    return out


def _where_quantity(meas: np.ndarray, sim: np.ndarray, observed: list[dict]) -> list[dict]:
    """Which measured quantity the gap is in: RMS relative gap of each, and its share."""
    rel = {"velocity_mm_s": (meas - sim) / np.maximum(np.abs(meas), 0.1)}
    for key in ("foot_z_amplitude_um", "body_z_peak_hz"):
        pairs = [(o[key]["measured"], o[key]["nominal"]) for o in observed if key in o]
        if pairs:
            m, n = np.array(pairs).T
            rel[key] = (m - n) / np.maximum(np.abs(m), 1e-12)
    ms = {k: float(np.mean(v**2)) for k, v in rel.items()}
    total = sum(ms.values()) or 1.0
    return [
        {"quantity": k, "conditions": len(rel[k]), "rms_relative_gap": float(np.sqrt(v)), "share": v / total}
        for k, v in sorted(ms.items(), key=lambda kv: -kv[1])
    ]


class _AmplitudeTable:
    """Speeds of the nominal robot at every condition with its drive amplitude scaled by
    ``AMPLITUDE_RATIO ** k``: one simulation of all conditions per level ``k``, made when a
    query first needs it and shared by every effect that only rescales the amplitude."""

    def __init__(self, cfg, conds, num, numerics_correction: np.ndarray | float, cache: bool = False):
        self.cfg, self.conds, self.num, self.numerics_correction = cfg, conds, num, numerics_correction
        self.use_cache = cache
        self.levels: dict[int, np.ndarray] = {}

    def speeds(self, scale: np.ndarray) -> np.ndarray:
        """Speeds for amplitude factors ``scale`` (queries x conditions), linear in log amplitude."""
        x = np.log(np.maximum(scale, 1e-3)) / np.log(AMPLITUDE_RATIO)  # a drive switched off: nearly so
        k0 = np.floor(x).astype(int)
        below = set(np.unique(k0).tolist())  # each query reads its level and the next
        missing = sorted((below | {k + 1 for k in below}) - set(self.levels))
        if missing:
            scaled = [replace(c, amplitude_v=c.amplitude_v * AMPLITUDE_RATIO**k) for k in missing for c in self.conds]
            raw = batch_speeds(self.cfg, scaled, self.num, [self.cfg.params], cache=self.use_cache)[:, 0]
            raw = raw.reshape(len(missing), -1)
            for k, row in zip(missing, raw, strict=True):
                self.levels[k] = row + self.numerics_correction
        first = min(self.levels)
        table = np.array(
            [self.levels.get(k, np.full(len(self.conds), np.nan)) for k in range(first, max(self.levels) + 1)]
        )
        cols = np.arange(len(self.conds))[None, :]
        w = x - k0
        return (1 - w) * table[k0 - first, cols] + w * table[k0 + 1 - first, cols]


class _Problem:
    """Simulated speeds of the nominal robot with an effect, memoised per parameter vector."""

    def __init__(
        self,
        cfg,
        mset,
        num,
        effect: Effect,
        numerics_correction=0.0,
        table: _AmplitudeTable | None = None,
        cache: bool = False,
    ):
        self.cfg, self.mset, self.num, self.effect = cfg, mset, num, effect
        self.use_cache = cache
        self.numerics_correction = numerics_correction
        self.names = list(effect.params)
        self.cache: dict[tuple, np.ndarray] = {}
        self.conds = [r.condition for r in mset.rows]
        defaults = effect.defaults()
        amplitude_only = bool(self.conds) and all(effect.amplitude_scale(c, defaults) is not None for c in self.conds)
        self.table = table if amplitude_only else None
        self._dense: tuple[np.ndarray, np.ndarray] | None = None

    def speeds(self, theta: tuple, mask: np.ndarray | None = None) -> np.ndarray:
        """Speeds at ``theta`` of the conditions in ``mask`` (all by default).

        Only the conditions not simulated yet at ``theta`` are simulated: a fold's search
        needs its training conditions alone, and the held-out ones only at its optimum.
        A condition's speed does not depend on what it is batched with.
        """
        key = tuple(round(float(t), 9) for t in theta)
        v = self.cache.setdefault(key, np.full(len(self.conds), np.nan))
        wanted = np.ones(len(self.conds), bool) if mask is None else mask
        missing = np.flatnonzero(wanted & np.isnan(v))
        if missing.size:
            values = dict(zip(self.names, key, strict=True))
            subset = [self.conds[i] for i in missing]
            effects = [(self.effect, values)]
            raw = batch_speeds(self.cfg, subset, self.num, [self.cfg.params], effects, cache=self.use_cache)[:, 0]
            v[missing] = raw + np.broadcast_to(self.numerics_correction, v.shape)[missing]
        return v.copy() if mask is None else v[mask]

    def dense(self) -> tuple[np.ndarray, np.ndarray] | None:
        """A dense sample of the unit cube and its interpolated speeds (amplitude-only effects)."""
        if self.table is None:
            return None
        if self._dense is None:
            d = len(self.names)
            if d <= 3:
                axis = np.linspace(0.0, 1.0, DENSE_POINTS[d])
                units = np.array(list(itertools.product(axis, repeat=d)))
            else:
                units = np.random.default_rng(2).random((2000, d))
            scale = np.array(
                [
                    [
                        self.effect.amplitude_scale(c, dict(zip(self.names, self.effect.from_unit(u), strict=True)))
                        for c in self.conds
                    ]
                    for u in units
                ]
            )
            self._dense = units, self.table.speeds(scale)
        return self._dense


@dataclass(frozen=True)
class _HeldOut:
    """One held-out region, judged on what its training conditions do not predict.

    The real robot is one leg draw for all its conditions, so its training residuals say
    where its held-out ones should lie: ``C_ht C_tt^-1 r_t`` (the residual covariance, leg
    variants' included). A model is judged on what is left, ``r_h - C_ht C_tt^-1 r_t``
    (mm/s). Judging the raw residual instead blames an effect for the spread of the robot's
    own legs where they scatter most (a weak tether on a robot whose stronger legs cancel it
    near resonance). Whitening what is left as well would weigh the conditions near a stall
    most, where a few variants understate the spread and a stall boundary a little off
    costs many sigmas.
    """

    label: str
    held: np.ndarray  # mask of the held-out conditions
    krige: np.ndarray  # C_ht C_tt^-1: the held-out residual expected from the training one
    whiten: np.ndarray  # C_tt^-1/2 (as the inverse of its Cholesky factor): the training chi-square

    @classmethod
    def of(cls, label: str, held: np.ndarray, cov: np.ndarray) -> _HeldOut:
        train = ~held
        factor = cho_factor(cov[np.ix_(train, train)], lower=True)
        krige = cho_solve(factor, cov[np.ix_(train, held)]).T
        whiten = solve_triangular(np.tril(factor[0]), np.eye(int(train.sum())), lower=True)
        return cls(label, held, krige, whiten)

    def left(self, meas: np.ndarray, speeds: np.ndarray) -> np.ndarray:
        """The held-out residual the training residual does not predict (mm/s).

        Only as much of the training residual as the robot's legs and the noise can make
        is carried over: scaled down where its chi-square exceeds what they make at two
        standard deviations (a gap of many spreads is not a leg draw, and carrying it
        over linearly would credit the nominal robot with predicting it).
        """
        resid = meas - speeds
        train = resid[~self.held]
        n = train.size
        chi2 = float(np.sum((self.whiten @ train) ** 2))
        plausible = n + 2.0 * np.sqrt(2.0 * n)
        weight = 1.0 if chi2 <= plausible else np.sqrt(plausible / chi2)
        return resid[self.held] - weight * (self.krige @ train)


def _chi2(resid: np.ndarray, cov: np.ndarray) -> float:
    """``r^T C^-1 r``: the squared gap weighed by the residual covariance."""
    return float(resid @ np.linalg.solve(cov, resid))


def _fit(problem: _Problem, meas: np.ndarray, cov: np.ndarray, train: np.ndarray, budget: int, starts=None):
    """Bounded search: a coarse grid (or Latin sample, or the given starts), then coordinate refinement.

    It searches the effect's unit cube (:meth:`Effect.to_unit`: linear, or logarithmic for
    parameters spanning decades); ``budget`` counts the starts and the trials. An effect that
    only rescales the drive amplitude starts instead from the best point of a dense grid
    evaluated on the amplitude table (no simulation per point), and from a second, distant
    one if that is about as good, with a grid-sized step.
    """
    effect = problem.effect
    d = len(effect.params)
    rng = np.random.default_rng(1)
    chol = np.linalg.cholesky(cov[np.ix_(train, train)])
    step = np.full(d, 0.25)
    dense = problem.dense() if starts is None else None
    if starts is not None:
        units = [effect.to_unit(st) for st in starts]
    elif dense is not None:  # the best distinct points of the interpolated landscape
        grid, predicted = dense
        r = solve_triangular(chol, (meas[train] - predicted[:, train]).T, lower=True)
        interpolated = np.sum(r * r, axis=0)
        units = []
        for q in np.argsort(interpolated):  # a second basin only if it is about as good
            if interpolated[q] > interpolated.min() + LIKELIHOOD_RATIO_95 or len(units) == SURROGATE_STARTS:
                break
            if all(np.max(np.abs(grid[q] - u)) >= 0.25 for u in units):
                units.append(grid[q])
        step = np.full(d, 1.0 / (DENSE_POINTS.get(d, 12) - 1))
    elif d == 1:
        units = [np.array([x]) for x in np.linspace(0.0, 1.0, 5)]
    elif d == 2:
        units = [np.array(p) for p in itertools.product(np.linspace(0.0, 1.0, 3), repeat=2)]
    else:  # the effect's defaults, each parameter alone away from them, and a Latin sample
        home = effect.to_unit(list(effect.defaults().values()))
        units = [home]
        for i in range(d):  # a step of 0.15 of the bounds: the first-order sub-models
            for end in sorted({min(1.0, home[i] + 0.15), max(0.0, home[i] - 0.15)} - {home[i]}):
                u = home.copy()
                u[i] = end
                units.append(u)
        units += list((rng.permutation(5)[:, None] + rng.random((5, d))) / 5)
    evaluated = []
    costs: dict[tuple, float] = {}

    def cost(u) -> float:
        key = tuple(np.round(u, 12))
        if key not in costs:
            theta = effect.from_unit(u)
            resid = meas[train] - problem.speeds(theta, train)
            if np.all(np.isfinite(resid)):
                r = solve_triangular(chol, resid, lower=True)
                costs[key] = float(r @ r)
            else:  # a simulation that diverged at these values (a stiff extreme of the bounds)
                costs[key] = np.inf
            evaluated.append((theta, costs[key]))
        return costs[key]

    best = min(units, key=cost)
    best_cost = cost(best)
    left = max(0, budget - len(units))
    while left > 0 and np.any(step > 1e-3):
        improved = False
        for i in range(d):
            for sgn in (1, -1):
                if left <= 0:
                    break
                trial = np.array(best, float)
                trial[i] = np.clip(trial[i] + sgn * step[i], 0.0, 1.0)
                left -= 1
                c = cost(trial)
                if c < best_cost:
                    best, best_cost, improved = trial, c, True
        if not improved:
            step = step / 2
    return effect.from_unit(best), best_cost, evaluated


def _intervals(effect: Effect, best, evaluated, threshold: float):
    """Likelihood-ratio intervals: the evaluated points with chi^2 within ``threshold`` of the best,
    widened to the nearest point outside that bracket them (or to the bound).

    The search samples a parameter only so finely, so the interval reaches out to the
    nearest rejected point along the parameter (one differing from an accepted point in that
    parameter alone, as the coordinate search makes them): an optimum surrounded by untried
    values is not reported as pinned down. Widths are judged in the unit cube the search uses.
    """
    names = list(effect.params)
    units = np.array([effect.to_unit(t) for t, _ in evaluated])
    cost = np.array([c for _, c in evaluated])
    good = cost <= cost.min() + threshold
    anchor = effect.to_unit(best)
    intervals, ident = {}, {}
    for i, n in enumerate(names):
        others = np.delete(np.arange(len(names)), i)
        lo, hi = units[good, i].min(), units[good, i].max()
        aligned = np.array(
            [
                np.any(np.all(np.abs(units[good][:, others] - u[others]) < 1e-9, axis=1)) if len(others) else True
                for u in units
            ],
            dtype=bool,
        )
        below = units[~good & aligned & (units[:, i] < lo), i]
        above = units[~good & aligned & (units[:, i] > hi), i]
        lo = below.max() if below.size else 0.0
        hi = above.min() if above.size else 1.0
        ends = []
        for end in (lo, hi):
            u = anchor.copy()
            u[i] = end
            ends.append(effect.from_unit(u)[i])
        intervals[n] = ends
        ident[n] = bool(hi - lo < 0.7)
    return intervals, ident


@dataclass(frozen=True)
class _Data:
    """What every fit of one diagnosis shares."""

    cfg: object  # the robot config
    mset: MeasurementSet
    num: Numerics  # the fits' numerics (time step and duration: see ``_fit_numerics``)
    meas: np.ndarray  # measured speeds (mm/s)
    cov: np.ndarray  # residual covariance (mm/s)^2
    nominal: np.ndarray  # the nominal robot's speeds
    folds: list[_HeldOut]
    settings: DiagnosisSettings
    numerics_correction: np.ndarray  # the gap's speed minus the fits' numerics' speed, nominal robot (mm/s)
    table: _AmplitudeTable  # speeds over drive amplitude, for amplitude-only effects


def _evaluate(effect, data: _Data, fold_starts=None, full_starts=None, budget: int | None = None):
    """Fit ``effect`` outside each held-out region, judge it inside; then fit it on everything.

    Returns the result, the best parameters of each fold (warm starts for pairs) and the
    speeds of the fit on all conditions.
    """
    meas, cov, nominal, folds = data.meas, data.cov, data.nominal, data.folds
    problem = _Problem(
        data.cfg, data.mset, data.num, effect, data.numerics_correction, data.table, cache=data.settings.cache
    )
    d = len(effect.params)
    if budget is None:  # a search from the amplitude table's best points needs fewer simulations
        if fold_starts is not None:
            budget = 4 + 2 * d
        else:
            budget = (SURROGATE_STARTS + 2 * d) if problem.table is not None else (8 + 4 * d + (2 * d if d > 2 else 0))
    before_sq, after_sq, fold_shrinks, bests = 0.0, 0.0, [], []
    for i, fold in enumerate(folds):
        best, _, _ = _fit(problem, meas, cov, ~fold.held, budget, None if fold_starts is None else fold_starts[i])
        bests.append(best)
        b = float(np.sum(fold.left(meas, nominal) ** 2))
        a = float(np.sum(fold.left(meas, problem.speeds(best)) ** 2))
        a = a if np.isfinite(a) else np.inf
        before_sq, after_sq = before_sq + b, after_sq + a
        fold_shrinks.append(1 - np.sqrt(a / b) if b > 0 else 0.0)
    n_held = sum(int(f.held.sum()) for f in folds) or 1
    rb, ra = np.sqrt(before_sq / n_held), np.sqrt(after_sq / n_held)
    shrink = float(1 - ra / rb) if rb > 0 else 0.0
    best, best_cost, evaluated = _fit(problem, meas, cov, np.ones(len(meas), bool), budget, full_starts)
    intervals, ident = _intervals(effect, best, evaluated, LIKELIHOOD_RATIO_95)
    result = EffectResult(
        name=effect.name,
        spec=effect.spec,
        params=dict(zip(problem.names, map(float, best), strict=True)),
        intervals=intervals,
        identifiable=ident,
        heldout_rmse_before_mm_s=float(rb),
        heldout_rmse_after_mm_s=float(ra),
        heldout_shrink=shrink,
        score=shrink - data.settings.param_penalty * d,
        n_params=d,
        fold_shrinks=[float(f) for f in fold_shrinks],
        fit_chi2=float(best_cost),
    )
    return result, bests, problem.speeds(best)


def _directed_test(results: list[EffectResult], null_chi2: float, inflation: float) -> dict | None:
    """The likelihood-ratio test of the library's best effect against the robot's own legs.

    The chi-square of the gap spreads its power over every direction the conditions span;
    an effect predicts one shape of gap, and the fall in chi-square from the null (the
    nominal robot, or with its overall gain or its legs' mean stiffness fitted if that fits
    better: a few Monte Carlo variants span a real robot's mean gain and stiffness poorly,
    and an effect that mimics one would otherwise pass for a gap) to the effect's fit on all
    conditions is at most chi-square with its number of parameters when there is no gap.
    Bonferroni over the candidates keeps the family's false-alarm rate at ``alpha``. It
    finds gaps the leg variants' spread hides from the omnibus test (a 0.83 mN tether on 12
    conditions: omnibus p = 0.41). The falls are divided by the gap's ``inflation``, as its
    own chi-square is.
    """
    tested = [r for r in results if r.n_params]
    if not tested:
        return None
    p_values = [
        min(1.0, len(tested) * _p_value(max(null_chi2 - r.fit_chi2, 0.0), r.n_params, inflation)) for r in tested
    ]
    k = int(np.argmin(p_values))
    return {
        "effect": tested[k].name,
        "chi2_drop": float(null_chi2 - tested[k].fit_chi2),
        "dof": tested[k].n_params,
        "p_value": p_values[k],
    }


def _calibrated(single: EffectResult, effect: Effect, gain: RobotGain, fold_bests: list, data: _Data):
    """Refit ``effect`` with the robot's overall gain beside it, warm-started from its single fit."""
    lo, hi = gain.bounds()[0]
    levels = (0.5 * (1.0 + lo), 1.0, 0.5 * (1.0 + hi))
    full = tuple(single.params.values())
    # a grid shared by every fold (evaluated once: the speeds are memoised) plus each fold's
    # own single-fit optimum at each gain level; a local search from the single fit alone
    # misses the joint optimum when the effect's stall boundary moves with the gain
    if len(effect.params) == 1:
        grid = [effect.from_unit([u]) for u in np.linspace(0.0, 1.0, 7)]
    else:
        grid = [tuple(fb) for fb in fold_bests] + [full]
    shared = [tuple(x) + (g,) for x in grid for g in levels]
    starts = [shared + [tuple(fb) + (g,) for g in levels] for fb in fold_bests]
    full_starts = shared + [full + (g,) for g in levels]
    budget = len(full_starts) + 4
    pair = Combination([effect, gain])
    result, _, speeds = _evaluate(pair, data, starts, full_starts, budget)
    (_, own), (_, scale) = pair.parts(result.params)
    (_, own_intervals), (_, scale_interval) = pair.parts(result.intervals)
    (_, own_identifiable), _ = pair.parts(result.identifiable)
    cal = EffectResult(
        name=single.name,
        spec=single.spec,
        params=own,
        intervals=own_intervals,
        identifiable=own_identifiable,
        heldout_rmse_before_mm_s=result.heldout_rmse_before_mm_s,
        heldout_rmse_after_mm_s=result.heldout_rmse_after_mm_s,
        heldout_shrink=result.heldout_shrink,
        score=result.heldout_shrink - data.settings.param_penalty * single.n_params,
        n_params=single.n_params,
        fold_shrinks=result.fold_shrinks,
        fit_chi2=result.fit_chi2,
        nuisance={"robot_gain_scale": scale["scale"], "robot_gain_scale_interval": scale_interval["scale"]},
    )
    return cal, speeds


def _fit_numerics(cfg, conds, num: Numerics, nominal: np.ndarray, sigma: np.ndarray, settings: DiagnosisSettings):
    """The fits' numerics (coarser step, shorter window) and per-condition correction to the gap's.

    Falls back to the gap's numerics where the correction is not small against the spread.
    """
    window = num.duration_s - num.transient_s
    if settings.fit_average_s is not None:
        window = min(window, settings.fit_average_s)
    factor = num.step_factor * max(settings.fit_step_factor, 1.0)
    fit = replace(num, step_factor=factor, duration_s=num.transient_s + window)
    gap_steps = [time_step(cfg, c, num) for c in conds]
    info = {
        "gap_time_steps_s": gap_steps,
        "fit_time_steps_s": gap_steps,
        "gap_duration_s": num.duration_s,
        "fit_duration_s": num.duration_s,
        "transient_s": num.transient_s,
        "step_correction_rms_mm_s": 0.0,
    }
    if fit == num:
        return num, np.zeros(len(conds)), info
    try:
        correction = nominal - batch_speeds(cfg, conds, fit, [cfg.params], cache=settings.cache)[:, 0]
    except ValueError as exc:  # the coarse step cannot resolve a drive
        info["fallback"] = str(exc)
        return num, np.zeros(len(conds)), info
    rms = float(np.sqrt(np.mean(correction**2)))
    relative = float(np.sqrt(np.mean((correction / sigma) ** 2)))
    info["step_correction_rms_mm_s"] = rms
    if relative > settings.max_step_correction:
        info["fallback"] = f"numerics correction {relative:.2f} of the spread > {settings.max_step_correction:g}"
        return num, np.zeros(len(conds)), info
    info["fit_time_steps_s"] = [time_step(cfg, c, fit) for c in conds]
    info["fit_duration_s"] = fit.duration_s
    return fit, correction, info


def _fit_pair(ra: EffectResult, rb: EffectResult, objects: dict, fold_bests: dict, data: _Data):
    """Fit the best two effects together, warm-started from their single fits."""
    a, b = objects[ra.name], objects[rb.name]
    pair = Combination([a, b])
    da, db = tuple(a.defaults().values()), tuple(b.defaults().values())
    full = tuple(ra.params.values()) + tuple(rb.params.values())
    starts = [
        [tuple(fa) + tuple(fb), tuple(fa) + db, da + tuple(fb), full]
        for fa, fb in zip(fold_bests[a.name], fold_bests[b.name], strict=True)
    ]
    result, _, speeds = _evaluate(pair, data, starts, [full])
    return pair, result, speeds


@dataclass
class _Gap:
    """Step 1: the measured speeds against the nominal robot and its leg variants."""

    conds: list
    meas: np.ndarray
    meas_std: np.ndarray
    nominal: np.ndarray
    sim_mean: np.ndarray
    sim_std: np.ndarray
    cov: np.ndarray  # measurement noise, the variants' covariance, and the uncertainty of their mean
    sigma: np.ndarray
    resid: np.ndarray
    chi2: float
    p_value: float
    n_variants: int
    null: _Null  # what a robot without a gap scores (:func:`_null_distribution`)

    @property
    def inflation(self) -> float:
        return self.null.inflation


def _spreads(mset: MeasurementSet, settings: DiagnosisSettings) -> tuple[np.ndarray, np.ndarray]:
    """Each condition's measurement noise (mm/s): the standard error of its measured mean, and
    the degrees of freedom of that estimate (its trials' less one, plus the prior's weight).

    A row's ``velocity_std_mm_s`` is the spread of its trials; with ``n_trials`` the mean's
    standard error is that spread over sqrt(n_trials), without it the spread is taken as the
    mean's own (as a set giving ranges does). A spread from three trials is itself uncertain:
    by chance the trials can agree to a fraction of their real scatter, and a chi-square at
    face value is then ruled by that one condition. So each row's spread is first pooled
    with the set's median relative spread (over the rows that carry speed) at
    ``spread_prior_trials`` trials' weight, as a conjugate prior would; rows without a spread
    take the set's typical one (``default_rel_std`` when no row has one). No condition's
    error falls below ``rel_floor`` of its speed.
    """
    speed = np.abs(np.array([r.velocity_mm_s for r in mset.rows]))
    given = np.array([np.nan if r.velocity_std_mm_s is None else r.velocity_std_mm_s for r in mset.rows])
    stated = np.array([r.n_trials or 0 for r in mset.rows], float)
    trials = np.where(stated > 0, stated, settings.default_trials)
    moving = ~np.isnan(given) & (speed > 10 * settings.floor_mm_s)
    typical_rel = float(np.median(given[moving] / speed[moving])) if moving.any() else settings.default_rel_std
    prior = typical_rel * speed  # (the floor is added to the noise once, in the gap's covariance)
    dof = np.maximum(trials - 1.0, 1.0)
    own = np.where(np.isnan(given), prior, given)
    pooled = np.sqrt((dof * own**2 + settings.spread_prior_trials * prior**2) / (dof + settings.spread_prior_trials))
    std = np.maximum(pooled / np.sqrt(np.maximum(stated, 1.0)), settings.rel_floor * speed)
    return std, np.where(np.isnan(given), settings.spread_prior_trials, dof + settings.spread_prior_trials)


def _variant_speeds(cfg, conds, num: Numerics, settings: DiagnosisSettings, noise: np.ndarray, meas: np.ndarray):
    """The nominal robot's and leg variants' speeds: ``settings.mc`` variants, or as many as
    :data:`MC_STEPS` need until the gap's chi-square settles (a few variants estimate the
    covariance across conditions poorly and underpower the test). Each count extends the
    last: the first n of more variants are the n variants (one seeded draw, in order)."""
    steps = (settings.mc,) if settings.mc is not None else MC_STEPS
    robots = [cfg.params] + variants(cfg, steps[-1], settings.seed)
    speeds = np.zeros((len(conds), 0))
    last = None
    for n in steps:
        more = robots[speeds.shape[1] : n + 1]
        speeds = np.hstack([speeds, batch_speeds(cfg, conds, num, more, cache=settings.cache)])
        cov = _covariance(speeds[:, 1:], noise)
        chi2 = _chi2(meas - speeds[:, 1:].mean(axis=1), cov)
        if last is not None and abs(chi2 - last) < MC_SETTLED * (last + 1.0):
            break
        last = chi2
    return speeds, cov


def _covariance(mc: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """Measurement variance, the variants' covariance, and the uncertainty of their mean."""
    deviation = mc - mc.mean(axis=1, keepdims=True)
    variant_cov = deviation @ deviation.T / max(mc.shape[1] - 1, 1)
    return np.diag(noise**2) + variant_cov * (1 + 1 / mc.shape[1])


NULL_DRAWS = 240  # robots without a gap scored for the null distribution (leave-one-out variants, noise redrawn)


@dataclass(frozen=True)
class _Null:
    """What a robot without a gap scores: ``scale`` x chi-square with ``dof`` degrees of freedom.

    Matched to the scores' mean and variance (Satterthwaite's approximation): a chi-square
    against an estimated covariance and estimated spreads is heavier-tailed than chi-square
    with one degree per condition, which a scale on its mean alone does not capture.
    """

    scale: float
    dof: float
    n_conds: int

    @property
    def inflation(self) -> float:
        """The null's mean over chi-square's (>= 1)."""
        return self.scale * self.dof / self.n_conds

    def p_value(self, chi2: float) -> float:
        """The chance of a chi-square this large without a gap."""
        return float(chi2_dist.sf(chi2 / self.scale, self.dof))


def _null_distribution(mc: np.ndarray, noise: np.ndarray, seed: int, redraw=None) -> _Null:
    """The distribution of the gap's chi-square for a robot without a gap.

    The covariance comes from a few dozen leg variants and the spreads from a few trials
    each, so a chi-square against them is heavier-tailed than chi-square (Hotelling's T^2;
    Student's t for the spreads): with the means of 3-5 trials on 14 conditions, a set
    without an effect scored p < 0.01 against 48 variants. Each variant in turn is taken as
    the real robot (its speeds plus a draw of the measurement noise, ``noise``) and judged
    against the others as :func:`_gap` judges the measurements, with the spreads estimated
    anew (``redraw(rng)``: the noise as a set's own few trials would estimate it; None: taken
    as known), :data:`NULL_DRAWS` times in all; a scaled chi-square is matched to the
    scores (:class:`_Null`), never lighter than chi-square itself. No simulation is added.
    """
    n_conds, n = mc.shape
    plain = _Null(1.0, float(n_conds), n_conds)
    if n < 3:
        return plain
    rng = np.random.default_rng(seed)
    scores = []
    for _ in range(-(-NULL_DRAWS // n)):
        for i in range(n):
            others = np.delete(mc, i, axis=1)
            real = mc[:, i] + rng.standard_normal(n_conds) * noise
            judged = noise if redraw is None else redraw(rng)
            scores.append(_chi2(real - others.mean(axis=1), _covariance(others, judged)))
    mean, var = float(np.mean(scores)), float(np.var(scores))
    if mean <= n_conds:
        return plain
    scale = max(var / (2.0 * mean), 1.0)
    return _Null(scale, mean / scale, n_conds)


def _spread_redraw(std: np.ndarray, dof: np.ndarray, least: np.ndarray, floor_mm_s: float):
    """Draws of the measurement noise as a set's own trials would estimate it (chi-square with ``dof``)."""

    def redraw(rng: np.random.Generator) -> np.ndarray:
        estimate = np.maximum(std * np.sqrt(rng.chisquare(dof) / dof), least)
        return np.sqrt(estimate**2 + floor_mm_s**2)

    return redraw


def _p_value(chi2: float, dof: int, inflation: float) -> float:
    """The chance of a likelihood-ratio chi-square this large without a gap, scaled by the gap's inflation."""
    return float(chi2_dist.sf(chi2 / inflation, dof))


def _gap(cfg, mset: MeasurementSet, num: Numerics, settings: DiagnosisSettings) -> _Gap:
    conds = [r.condition for r in mset.rows]
    meas = np.array([r.velocity_mm_s for r in mset.rows])
    meas_std, spread_dof = _spreads(mset, settings)
    noise = np.sqrt(meas_std**2 + settings.floor_mm_s**2)
    speeds, cov = _variant_speeds(cfg, conds, num, settings, noise, meas)
    nominal, mc = speeds[:, 0], speeds[:, 1:]
    sim_mean, sim_std = mc.mean(axis=1), mc.std(axis=1, ddof=1)
    resid = meas - sim_mean
    chi2 = _chi2(resid, cov)
    least = settings.rel_floor * np.abs(meas)
    null = _null_distribution(
        mc, noise, settings.seed, _spread_redraw(meas_std, spread_dof, least, settings.floor_mm_s)
    )
    p_value = null.p_value(chi2)
    sigma = np.sqrt(np.diag(cov))
    return _Gap(conds, meas, meas_std, nominal, sim_mean, sim_std, cov, sigma, resid, chi2, p_value, mc.shape[1], null)


@dataclass
class _Candidates:
    """Steps 2-4: every effect fitted, ranked by score, and what each fit left."""

    results: list[EffectResult]
    objects: dict[str, Effect]
    fold_bests: dict[str, list]
    fitted: dict[str, np.ndarray]
    tried: list[dict] = field(default_factory=list)  # pairs fitted, ranked or not

    def rank(self) -> None:
        self.results.sort(key=lambda r: -r.score)


def _call(job: tuple):
    """One fit, in whichever process the runner runs it: ``(function, *arguments)``."""
    fn, *args = job
    return fn(*args)


Runner = LocalExecutor | DaskExecutor


def _fit_effects(effects: list[Effect], nulls: list[Effect], data: _Data, runner: Runner, progress):
    """Steps 2-3a: each effect, and each null of the robot's own legs alone (the nulls of the
    directed test, which a verdict must beat: the real robot is one leg draw), fitted on all
    conditions and on every held-out region's training half. Returns the candidates and the
    nulls' results by name."""
    found = _Candidates([], {e.name: e for e in effects}, {}, {})
    tried = effects + nulls
    null_results, jobs = {}, [(_evaluate, e, data) for e in tried]
    for k, (effect, out) in enumerate(zip(tried, runner.imap(_call, jobs), strict=True)):
        if progress:
            label = f"{effect.name} alone (a null of the robot's own legs)" if effect in nulls else effect.name
            progress(f"fitted {k + 1}/{len(tried)}: {label}")
        if effect in nulls:
            null_results[effect.name] = out[0]
        else:
            result, found.fold_bests[effect.name], found.fitted[effect.name] = out
            found.results.append(result)
    found.rank()
    return found, null_results


def _robot_draw(cfg, settings: DiagnosisSettings) -> list[Effect]:
    """The robot's own leg draw: its overall gain and its legs' mean stiffness, each bounded by
    ``gain_sigmas`` spreads of its legs' mean; none where the variation gives no room. They are
    the nulls (``robot_nulls``); the gain is also the nuisance fitted beside the best effects
    (``calibrate_top``)."""
    draw: list[Effect] = []
    for kind, rel_std in ((RobotGain, cfg.variation.gain_rel_std), (RobotStiffness, cfg.variation.stiffness_rel_std)):
        bound = settings.gain_sigmas * rel_std / np.sqrt(cfg.params.n_legs)
        if 0.0 < bound < 1.0:
            draw.append(kind(min(bound, 0.5)))
    return draw


def _calibrate(found: _Candidates, gain: RobotGain, data: _Data, settings: DiagnosisSettings, runner: Runner, progress):
    """Step 3b: the best-fitting effects refitted with the robot's gain as a nuisance, kept where better."""
    candidates = sorted((r for r in found.results if r.n_params), key=lambda r: r.fit_chi2)[: settings.calibrate_top]
    jobs = [(_calibrated, r, found.objects[r.name], gain, found.fold_bests[r.name], data) for r in candidates]
    for single, (cal, speeds) in zip(candidates, runner.imap(_call, jobs), strict=True):
        if progress:
            progress(f"{single.name} with the robot gain: held-out shrink {cal.heldout_shrink:.2f}")
        if cal.heldout_shrink > single.heldout_shrink:
            found.results[found.results.index(single)] = cal
            found.fitted[single.name] = speeds
    found.rank()


def _try_pairs(found: _Candidates, gap: _Gap, data: _Data, settings: DiagnosisSettings, runner: Runner, progress):
    """Step 4: the best effect with each of the next few, where it alone leaves a significant gap.

    A pair is ranked only if it clearly beats both its parts on the held-out conditions
    (the runners-up may be all but tied).
    """
    results = found.results
    if len(results) < 2:
        return
    left = gap.null.p_value(_chi2(gap.meas - found.fitted[results[0].name], gap.cov))
    if not left < settings.alpha:
        return
    ra = results[0]
    partners = [r for r in results[1:] if "+" not in r.name][: settings.pair_partners]
    jobs = [(_fit_pair, ra, rb, found.objects, found.fold_bests, data) for rb in partners]
    for rb, (pair, result, speeds) in zip(partners, runner.imap(_call, jobs), strict=True):
        found.fitted[pair.name] = speeds
        found.objects[pair.name] = pair
        if progress:
            progress(f"pair {pair.name}: held-out shrink {result.heldout_shrink:.2f}")
        margin = max(ra.heldout_shrink, rb.heldout_shrink) + settings.pair_margin
        clearly_better = result.heldout_shrink >= margin
        if clearly_better:
            found.results = sorted(found.results + [result], key=lambda r: -r.score)
        found.tried.append({"effect": pair.name, "heldout_shrink": result.heldout_shrink, "ranked": clearly_better})


def _features(mset: MeasurementSet) -> np.ndarray:
    """The conditions as points in a unit cube: each varied number scaled to [0, 1], each surface a 0/1 axis."""
    cols = []
    for var in NUMERIC_VARIABLES:
        vals = np.array([getattr(r.condition, var) for r in mset.rows], float)
        if np.ptp(vals) > 0:
            cols.append((vals - vals.min()) / np.ptp(vals))
    surfaces = sorted({r.condition.surface for r in mset.rows})
    if len(surfaces) > 1:
        cols += [np.array([r.condition.surface == sf for r in mset.rows], float) for sf in surfaces]
    return np.array(cols).T if cols else np.zeros((len(mset.rows), 1))


YARDSTICK_LENGTHS = (0.3, 0.6, 1.2)  # length scales of the discrepancy, in units of each variable's range
YARDSTICK_AMPLITUDES = (0.5, 1.0, 2.0)  # its amplitudes, relative to the training residual's RMS


def _yardstick(mset: MeasurementSet, gap: _Gap, folds: list[_HeldOut]) -> dict:
    """A flexible effect-free correction judged as the effects are: a Gaussian-process discrepancy.

    Kennedy and O'Hagan's calibration adds to the model a smooth unknown function of the
    conditions; here a squared-exponential process with a constant term, on top of the
    residual covariance (measurement, leg variants), its amplitude and length scale chosen
    by marginal likelihood on each held-out region's training conditions alone. It predicts
    the held-out residual from the training one; its held-out shrink is what "something
    smooth" explains, and a named effect must explain more.
    """
    x = _features(mset)
    sq_dist = np.sum((x[:, None, :] - x[None, :, :]) ** 2, axis=2)  # the same for every region
    resid = gap.meas - gap.nominal
    before_sq, after_sq, shrinks, chosen = 0.0, 0.0, [], []
    for fold in folds:
        t, h = ~fold.held, fold.held
        base = float(np.sqrt(np.mean(resid[t] ** 2))) or 1e-9
        best = None
        for ell in YARDSTICK_LENGTHS:
            d2 = sq_dist / ell**2
            for a in YARDSTICK_AMPLITUDES:
                k = (a * base) ** 2 * (np.exp(-0.5 * d2) + 1.0)
                c_tt = gap.cov[np.ix_(t, t)] + k[np.ix_(t, t)]
                factor = cho_factor(c_tt, lower=True)
                alpha = cho_solve(factor, resid[t])
                evidence = -0.5 * resid[t] @ alpha - np.sum(np.log(np.diag(factor[0])))
                if best is None or evidence > best[0]:
                    best = (evidence, ell, a, k, alpha)
        _, ell, a, k, alpha = best
        predicted = (gap.cov[np.ix_(h, t)] + k[np.ix_(h, t)]) @ alpha
        b = float(np.sum(fold.left(gap.meas, gap.nominal) ** 2))
        left = float(np.sum((resid[h] - predicted) ** 2))
        before_sq, after_sq = before_sq + b, after_sq + left
        shrinks.append(1 - np.sqrt(left / b) if b > 0 else 0.0)
        chosen.append({"region": fold.label, "length_scale": ell, "amplitude_mm_s": a * base})
    shrink = float(1 - np.sqrt(after_sq / before_sq)) if before_sq > 0 else 0.0
    return {"heldout_shrink": shrink, "fold_shrinks": [float(v) for v in shrinks], "hyperparameters": chosen}


def _refusal(
    best: EffectResult, null_chi2: float, nulls: dict, yardstick: dict | None, settings, null: _Null
) -> str | None:
    """Why ``best`` may not be named, or ``None``: the verdict rules beyond the held-out shrink."""
    if best.heldout_shrink < settings.min_shrink:
        return f"shrinks the held-out gap by {100 * best.heldout_shrink:.0f} % < {100 * settings.min_shrink:.0f} %"
    if not best.fit_chi2 < null_chi2:
        return f"fits all conditions no better than the robot alone (chi2 {best.fit_chi2:.1f} >= {null_chi2:.1f})"
    misfit = null.p_value(best.fit_chi2)
    if misfit < settings.misfit_alpha:
        return (
            f"explains only part of the gap: its fit on all conditions leaves chi2 {best.fit_chi2:.1f} "
            f"(p = {misfit:.2g} for a robot without a gap)"
        )
    for name, own in nulls.items():
        if own.heldout_shrink >= best.heldout_shrink + settings.null_margin:
            return (
                f"the robot's own legs ({name} alone) explain the held-out gap as well "
                f"({100 * own.heldout_shrink:.0f} % against {100 * best.heldout_shrink:.0f} %)"
            )
    if yardstick is not None and best.fold_shrinks:
        # region by region (the median): pooled, the region with the largest gap alone would decide
        own, smooth = float(np.median(best.fold_shrinks)), float(np.median(yardstick["fold_shrinks"]))
        if own <= smooth + settings.yardstick_margin:
            return (
                f"an effect-free smooth correction explains as much (median held-out region shrink "
                f"{100 * smooth:.0f} % against {100 * own:.0f} %)"
            )
    return None


def _verdict(
    significant: bool,
    gap: _Gap,
    directed,
    found: _Candidates,
    gain,
    nulls: dict,
    settings: DiagnosisSettings,
    null_chi2: float = np.inf,
    yardstick: dict | None = None,
    where: list[dict] | None = None,
) -> tuple[dict, list]:
    """Step 5: the verdict (``none``, an effect, or ``unexplained``) and the corrected model's parts.

    The best-ranked effect that passes every rule of :func:`_refusal` is named; with a
    significant gap and none passing, ``unexplained``, with the regions the gap is in.
    """
    results = found.results
    if not significant:
        reason = f"no significant gap (chi2 {gap.chi2:.1f} on {len(gap.conds)} conditions, p = {gap.p_value:.3g}"
        if directed is not None:
            reason += f"; best effect {directed['effect']}: p = {directed['p_value']:.3g}"
        return {"effect": "none", "heldout_shrink": 0.0, "reason": reason + ")"}, []
    refused = []
    for best in results:
        why = _refusal(best, null_chi2, nulls, yardstick, settings, gap.null)
        if why is not None:
            refused.append({"effect": best.name, "reason": why})
            continue
        chosen = found.objects[best.name]
        parts = chosen.parts(best.params) if isinstance(chosen, Combination) else [(chosen, best.params)]
        if best.nuisance:  # fitted beside the gain nuisance: the corrected model carries it too
            parts.append((gain, {"scale": best.nuisance["robot_gain_scale"]}))
        verdict = {
            "effect": best.name,
            "spec": best.spec,
            "heldout_shrink": best.heldout_shrink,
            "params": best.params,
            "effects": [{"name": e.spec, "params": v} for e, v in parts],
            "reason": f"shrinks the held-out gap by {100 * best.heldout_shrink:.0f} %",
            "refused": refused,
        }
        return verdict, parts
    top = results[0].heldout_shrink if results else 0.0
    reason = f"{results[0].name}: {refused[0]['reason']}" if results else "no candidate effects"
    if results and not any(r.fold_shrinks for r in results):
        reason = "no held-out region to judge an effect on (a swept variable needs three levels or more)"
    regions = [w["region"] for w in (where or [])[:2]]
    if regions:
        reason += f"; the gap lies at {' and '.join(regions)}"
    return {"effect": "unexplained", "heldout_shrink": top, "reason": reason, "refused": refused, "where": regions}, []


def _per_condition(mset: MeasurementSet, gap: _Gap, corrected: np.ndarray | None) -> list[dict]:
    rows = zip(mset.rows, gap.meas, gap.meas_std, gap.sim_mean, gap.sim_std, gap.sigma, strict=True)
    return [
        {
            "condition": r.id,
            "frequency_hz": r.condition.frequency_hz,
            "amplitude_v": r.condition.amplitude_v,
            "surface": r.condition.surface,
            "payload_ratio": r.condition.payload_ratio,
            "measured_mm_s": float(m),
            "measured_std_mm_s": float(ms),
            "simulated_mm_s": float(s),
            "simulated_std_mm_s": float(ss),
            "residual_mm_s": float(m - s),
            "z": float((m - s) / sg),
            "corrected_mm_s": None if corrected is None else float(corrected[i]),
        }
        for i, (r, m, ms, s, ss, sg) in enumerate(rows)
    ]


def diagnose(
    mset: MeasurementSet,
    effects: list[Effect] | None = None,
    settings: DiagnosisSettings = DiagnosisSettings(),
    progress=None,
    runner: Runner | None = None,
) -> dict:
    """Diagnose a measurement set; returns the report (``microwalk-diagnosis/1``) as a dict.

    The steps (docs/diagnosis.md): the gap and its significance (:func:`_gap`); every
    effect, and the robot's own gain as the null, fitted with held-out regions
    (:func:`_fit_effects`); the gain as a nuisance (:func:`_calibrate`); pairs
    (:func:`_try_pairs`); the verdict (:func:`_verdict`); the traces and observables of the
    corrected model. ``runner`` runs each step's fits side by side (default: one after
    another here).
    """
    t0 = time.perf_counter()
    runner = runner or LocalExecutor(1)
    settings = settings or DiagnosisSettings()
    cfg = load_robot(mset.robot)
    measured_traces = traces.load_all(mset.rows)  # a bad bag fails now, not after the fits
    effects = effects if effects is not None else [cls() for cls in BUILTIN.values()]
    num = Numerics(duration_s=settings.duration_s, transient_s=settings.transient_s, fast=settings.fast_steps)
    bad = unresolved(cfg, [r.condition for r in mset.rows], num)  # before anything is simulated
    if bad:
        i, why = bad[0]
        raise MeasurementError(f"{mset.path / 'conditions.csv'}: condition {mset.rows[i].id}: frequency_hz {why}")
    gap = _gap(cfg, mset, num, settings)
    carrying = np.abs(gap.meas) > CARRYING_SIGMAS * gap.sigma
    folds = [_HeldOut.of(label, held, gap.cov) for label, held in _folds(mset, carrying)]
    fit_num, numerics_correction, fit_numerics = _fit_numerics(cfg, gap.conds, num, gap.nominal, gap.sigma, settings)
    table = _AmplitudeTable(cfg, gap.conds, fit_num, numerics_correction, cache=settings.cache)
    data = _Data(cfg, mset, fit_num, gap.meas, gap.cov, gap.nominal, folds, settings, numerics_correction, table)
    draw = _robot_draw(cfg, settings)
    nulls = draw if settings.robot_nulls else []
    gain = next((n for n in draw if isinstance(n, RobotGain)), None) if settings.calibrate_top > 0 else None
    found, null_results = _fit_effects(effects, nulls, data, runner, progress)
    null_chi2 = min([_chi2(gap.meas - gap.nominal, gap.cov)] + [r.fit_chi2 for r in null_results.values()])
    directed = _directed_test(found.results, null_chi2, gap.inflation)
    significant = gap.p_value < settings.alpha or (directed is not None and directed["p_value"] < settings.alpha)
    if significant and gain is not None:
        _calibrate(found, gain, data, settings, runner, progress)
    if significant:
        _try_pairs(found, gap, data, settings, runner, progress)
    yardstick = _yardstick(mset, gap, folds) if folds else None
    where = _where(mset, gap.resid)
    verdict, parts = _verdict(
        significant, gap, directed, found, gain, null_results, settings, null_chi2, yardstick, where
    )
    corrected = found.fitted[verdict["effect"]] if parts else None
    if progress and (measured_traces or any(r.foot_z_amplitude_um or r.body_z_peak_hz for r in mset.rows)):
        progress("traces and observables")
    trace_report = traces.compare(cfg, mset.rows, parts, measured_traces)
    observed = traces.observables(cfg, mset.rows, parts, num)
    return {
        "format": REPORT_FORMAT,
        "set": str(mset.path),
        "robot": mset.robot,
        "surface": mset.surface,
        "settings": asdict(settings),
        "numerics": fit_numerics,
        "gap": {
            "significant": significant,
            "chi2": gap.chi2,
            "p_value": gap.p_value,
            "null_inflation": gap.inflation,
            "null_dof": gap.null.dof,
            "directed": directed,
            "rmse_mm_s": float(np.sqrt(np.mean(gap.resid**2))),
            "leg_variants": gap.n_variants,
            "per_condition": _per_condition(mset, gap, corrected),
        },
        "where": where,
        "where_quantity": _where_quantity(gap.meas, gap.sim_mean, observed),
        "heldout_regions": [f.label for f in folds],
        "effects": [asdict(r) for r in found.results],
        "robot_nulls": {
            n.name: {**asdict(null_results[n.name]), "meaning": n.meaning} for n in nulls if n.name in null_results
        },
        "yardstick": yardstick,
        "pairs_tried": found.tried,
        "verdict": verdict,
        "traces": trace_report,
        "observables": observed,
        "seconds": time.perf_counter() - t0,
    }
