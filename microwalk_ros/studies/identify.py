"""Identification: named unstated parameters fitted on named training checks, every other check predicted.

A robot config states what the paper states; what it does not (a forward bending
frequency, a gain) can be *identified*: searched within physical bounds so that the
training checks (:mod:`.facts`, those with a target range) come closest to the middle of
their ranges. Which checks train is given by the caller before anything is measured;
every other check of the robot is then reported as a prediction of the identified robot.
The identified config is the original with the parameters' values and sources replaced.

A parameter is a dotted path to a ``{value, unit, source}`` entry of the robot YAML
(``legs.forward_frequency_ratio``), searched in that entry's own unit within the bounds
given (or the entry's own ``bounds``); a list value is set to one number for every entry.

With the value, each parameter's *holding interval* is reported: the connected interval
around the identified value over which every training check holds, the other parameters
held at their identified values, its edges located by bisection to within
:data:`EDGE_TOLERANCE` of the bounds' width (an edge at a bound means the checks hold up
to it). Tried values on the same line outside it where the checks also hold (a check's
verdict need not change only once) are reported beside it. With several parameters, each
one's range with the others free is reported too (:func:`_joint_extent`): parameters that
trade off hold far beyond their intervals at the optimum. Both are set-membership ranges
on the checks' ranges, not confidence intervals: the checks state ranges, not
measurements with errors.
"""

from __future__ import annotations

import copy
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from scipy.optimize import minimize, minimize_scalar

from ..io.config import ConfigError, RobotConfig, load_robot, resolve_robot_path
from .facts import CALIBRATED, CHECKS, Outcome, evaluate

MAX_PARAMETERS = 3
EDGE_TOLERANCE = 0.005  # of a parameter's searched width: how closely a holding interval's edges are located


@dataclass(frozen=True)
class Parameter:
    """One unstated parameter: its YAML path and the physical bounds searched (in its entry's unit)."""

    path: str
    low: float
    high: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.low) and np.isfinite(self.high) and self.low < self.high):
            raise ValueError(
                f"parameter {self.path}: bounds must be finite with low < high, got {self.low}, {self.high}"
            )

    @classmethod
    def parse(cls, text: str) -> Parameter:
        """``PATH=LOW:HIGH``, e.g. ``legs.forward_frequency_ratio=1.0:1.75``."""
        try:
            path, bounds = text.split("=", 1)
            low, high = (float(v) for v in bounds.split(":", 1))
        except ValueError:
            raise ValueError(
                f"parameter {text!r}: expected PATH=LOW:HIGH, e.g. legs.forward_frequency_ratio=1.0:1.75"
            ) from None
        return cls(path.strip(), low, high)


@dataclass(frozen=True)
class Identification:
    """What :func:`identify` found, and the predictions of the identified robot."""

    robot: str
    parameters: tuple[Parameter, ...]
    train: tuple[str, ...]
    values: np.ndarray  # (parameters,)
    distance: float  # the training checks' summed distance from their ranges' middles at ``values``
    holding: tuple[tuple[float, float] | None, ...]  # per parameter: its holding interval (None: no value holds)
    also_holding: tuple[tuple[float, ...], ...]  # per parameter: tried values on its line, outside it, that hold
    holding_jointly: tuple[tuple[float, float] | None, ...]  # per parameter: its range, the others free (None: one)
    evaluations: int
    trained: tuple[Outcome, ...]
    predicted: tuple[Outcome, ...]
    config_text: str  # the identified robot YAML

    def as_dict(self) -> dict:
        return {
            "robot": self.robot,
            "train": list(self.train),
            "parameters": [
                {
                    "path": p.path,
                    "bounds": [p.low, p.high],
                    "value": float(v),
                    "training_checks_hold_over": None if h is None else list(h),
                    "edges_located_to": EDGE_TOLERANCE * (p.high - p.low),
                    "also_hold_at": list(a),
                    "training_checks_hold_over_with_the_others_free": None if j is None else list(j),
                }
                for p, v, h, a, j in zip(
                    self.parameters, self.values, self.holding, self.also_holding, self.holding_jointly, strict=True
                )
            ],
            "distance": self.distance,
            "evaluations": self.evaluations,
            "trained": [o.as_dict() for o in self.trained],
            "predicted": [o.as_dict() for o in self.predicted],
        }


def _entry(data: dict, path: str) -> dict:
    node = data
    for key in path.split("."):
        if not isinstance(node, dict) or key not in node:
            raise ConfigError(
                f"{path}: no such entry in the robot config; add it with its unit (and a source) before identifying it"
            )
        node = node[key]
    if not isinstance(node, dict) or "value" not in node:
        raise ConfigError(f"{path}: not a {{value, unit, source}} entry")
    return node


def _set(data: dict, parameters: tuple[Parameter, ...], values, sources=None) -> dict:
    out = copy.deepcopy(data)
    for i, (p, v) in enumerate(zip(parameters, values, strict=True)):
        entry = _entry(out, p.path)
        entry["value"] = [float(v)] * len(entry["value"]) if isinstance(entry["value"], list) else float(v)
        if sources is not None:
            entry["source"] = sources[i]
    return out


def _parameter(spec: Parameter | str, data: dict) -> Parameter:
    """``PATH=LOW:HIGH``, or ``PATH`` with the bounds its config entry gives (``bounds: {value: [low, high]}``)."""
    if isinstance(spec, Parameter):
        return spec
    if "=" in spec:
        return Parameter.parse(spec)
    bounds = _entry(data, spec).get("bounds")
    if not isinstance(bounds, dict) or "value" not in bounds:
        raise ValueError(f"{spec}: its config entry gives no bounds; give them as {spec}=LOW:HIGH")
    low, high = bounds["value"]
    return Parameter(spec, float(low), float(high))


def identify(
    robot: str | Path,
    parameters: list[Parameter | str],
    train: list[str],
    predict: list[str] | None = None,
    grid: int | None = None,
) -> Identification:
    """Fit ``parameters`` of ``robot`` on the ``train`` checks; judge ``predict``.

    ``predict`` defaults to every other check stated for the robot, except the calibrations
    loading a config fits (:data:`.facts.CALIBRATED`); a check cannot both train and predict.
    """
    train = tuple(dict.fromkeys(train))
    path = resolve_robot_path(robot).resolve()
    data = yaml.safe_load(path.read_text())
    parameters = tuple(_parameter(p, data) for p in parameters)
    if not 1 <= len(parameters) <= MAX_PARAMETERS:
        raise ValueError(f"identify fits 1 to {MAX_PARAMETERS} parameters, got {len(parameters)}")
    if not train:
        raise ValueError("name at least one training check")
    base = load_robot(path)
    name = base.params.name
    for t in train:
        if t not in CHECKS:
            raise ValueError(f"no check {t!r}; known: {', '.join(CHECKS)}")
        if CHECKS[t].target is None:
            raise ValueError(f"check {t!r} states a trend, not a range: it cannot train (give one with a range)")
        if CHECKS[t].robot != name:
            raise ValueError(f"check {t!r} is stated for {CHECKS[t].robot}, not {name}")
    fitted = tuple(dict.fromkeys(CALIBRATED + train))  # loading a config fits the calibrations
    if predict is None:
        predict = [c.name for c in CHECKS.values() if c.robot == name and c.name not in fitted]
    leak = sorted(set(predict) & set(fitted))
    if leak:
        raise ValueError(f"checks both train and predict: {', '.join(leak)}")
    for p in parameters:
        _entry(data, p.path)

    tried: list[tuple[np.ndarray, float, bool, list[Outcome]]] = []  # values, distance, all hold, outcomes
    with tempfile.TemporaryDirectory(prefix="microwalk-identify-") as tmp:

        def config(values) -> RobotConfig:
            # a file per trial: configs are cached by path, modification time and size
            trial = Path(tmp) / f"trial{len(tried):04d}_{path.name}"
            trial.write_text(yaml.safe_dump(_set(data, parameters, values), sort_keys=False))
            return load_robot(trial)

        def distance(values) -> float:
            values = np.clip(np.asarray(values, dtype=float), [p.low for p in parameters], [p.high for p in parameters])
            try:
                cfg = config(values)
            except (ConfigError, ValueError):
                tried.append((values, np.inf, False, []))
                return 1e12
            outcomes = evaluate(list(train), robots={name: cfg}, trained=fitted)
            d = sum(o.check.distance(o.value) for o in outcomes)
            tried.append((values, d, all(o.holds for o in outcomes), outcomes))
            return d if np.isfinite(d) else 1e12

        best = _search(distance, parameters, grid)
        # the search measured the training checks at every value it tried, the best among them
        found = next((t for t in tried if np.array_equal(t[0], best)), None)
        if found is None:  # (an optimiser reporting a point it did not pass to the distance)
            distance(best)
            found = tried[-1]
        _, d_best, holds_best, trained = found
        predicted = evaluate(list(predict), robots={name: config(best)}, trained=fitted)

        def holds(values) -> bool:
            distance(values)
            return tried[-1][2]

        holding = [
            _holding_interval(i, best, parameters, tried, holds) if holds_best else None for i in range(len(parameters))
        ]
        jointly = [
            _joint_extent(i, best, holding, parameters, tried, distance) if holds_best and len(parameters) > 1 else None
            for i in range(len(parameters))
        ]
    also = tuple(
        tuple(sorted({x for x, good in _on_line(tried, best, i) if good and (h is None or not h[0] <= x <= h[1])}))
        for i, h in enumerate(holding)
    )
    sources = [
        f"identified: microwalk identify on {', '.join(train)} (data/paper_facts.yaml), searched over "
        f"[{p.low:g}, {p.high:g}]: {best[i]:.4g}"
        + (f"; {describe_interval(p, h, len(parameters), also[i], jointly[i])}" if h else "")
        for i, (p, h) in enumerate(zip(parameters, holding, strict=True))
    ]
    text = yaml.safe_dump(_set(data, parameters, best, sources), sort_keys=False, width=120)
    return Identification(
        robot=name,
        parameters=parameters,
        train=train,
        values=best,
        distance=float(d_best),
        holding=tuple(holding),
        also_holding=also,
        holding_jointly=tuple(jointly),
        evaluations=len(tried),
        trained=tuple(trained),
        predicted=tuple(predicted),
        config_text=text,
    )


def describe_interval(
    p: Parameter,
    holding: tuple[float, float],
    n_parameters: int = 1,
    also: tuple[float, ...] = (),
    jointly: tuple[float, float] | None = None,
) -> str:
    """The holding interval in words, as the identified config's source and ``microwalk identify`` give it."""

    def span(lo: float, hi: float) -> str:
        at = [" (the bound)" if edge == bound else "" for edge, bound in ((lo, p.low), (hi, p.high))]
        return f"[{lo:.4g}{at[0]}, {hi:.4g}{at[1]}]"

    return (
        f"the training checks hold over {span(*holding)}, edges to within {EDGE_TOLERANCE * (p.high - p.low):.2g}"
        + (", the other parameters at their identified values" if n_parameters > 1 else "")
        + (f" (apart from it, also at {', '.join(f'{x:.4g}' for x in also)} of the values tried)" if also else "")
        + (f"; with the others free, over at least {span(*jointly)}" if jointly is not None else "")
    )


def _on_line(tried, best, i) -> list[tuple[float, bool]]:
    """Parameter ``i``'s value and whether every training check held, at the tried points whose others are ``best``."""
    others = np.delete(best, i)
    return [(float(v[i]), good) for v, _, good, _ in tried if np.allclose(np.delete(v, i), others)]


def _holding_interval(i, best, parameters, tried, holds) -> tuple[float, float]:
    """Parameter ``i``'s holding interval around ``best`` (where every training check holds).

    The other parameters stay at ``best``; each edge is located by :func:`_edge`.
    """
    return _edge(i, best, -1.0, parameters, tried, holds), _edge(i, best, 1.0, parameters, tried, holds)


def _edge(i, anchor, side, parameters, tried, holds) -> float:
    """How far parameter ``i`` goes from the holding point ``anchor`` towards ``side`` with the checks holding.

    The other parameters stay at ``anchor``. The points already tried on that line bracket
    the nearest value where a check fails (or the bound, tried if it was not); the edge is
    then bisected to :data:`EDGE_TOLERANCE` of the searched width. ``holds`` measures the
    checks at a point (and records it in ``tried``).
    """
    p = parameters[i]
    bound = p.low if side < 0 else p.high
    tol = EDGE_TOLERANCE * (p.high - p.low)
    inside = float(anchor[i])
    line = _on_line(tried, anchor, i)  # the points tried so far (a failing bound tried below adds none between)
    failing = [x for x, good in line if not good and side * (x - inside) > 0]
    if not failing:  # the bound holds if it was tried (it did not fail); else try it
        at_bound = np.array(anchor, dtype=float)
        at_bound[i] = bound
        if any(x == bound for x, _ in line) or holds(at_bound):
            return float(bound)
        failing = [bound]
    outside = min(failing, key=lambda x: side * (x - inside))
    between = [x for x, good in line if good and 0 < side * (x - inside) < side * (outside - inside)]
    if between:
        inside = max(between, key=lambda x: side * (x - inside))
    while abs(outside - inside) > tol:
        mid = np.array(anchor, dtype=float)
        mid[i] = 0.5 * (inside + outside)
        if holds(mid):
            inside = float(mid[i])
        else:
            outside = float(mid[i])
    return float(inside)


def _joint_extent(i, best, holding, parameters, tried, distance) -> tuple[float, float]:
    """How far parameter ``i`` ranges over the points found where every check holds, the others free.

    Parameters that trade off give a holding set stretched along a slanted direction, which
    the intervals along each parameter's own line (``holding``, the others at ``best``) cut
    across. A quadratic model of the training distance around ``best``, its curvature along
    each parameter from the points already tried at those intervals' edges and across each
    pair from one point more, gives the direction in which ``i`` goes furthest for the same
    distance; the edge along that ray from ``best`` is bisected on the checks' verdict. The
    extent is that of every holding point tried, so it contains ``holding[i]``; every edge is
    a point where the checks hold, so it is an inner estimate of the holding set's extent.
    ``distance`` measures the training checks at a point (and records it in ``tried``).
    """
    d = len(parameters)
    low = np.array([p.low for p in parameters])
    high = np.array([p.high for p in parameters])
    best = np.asarray(best, dtype=float)
    half = np.array(
        [max(0.5 * (h[1] - h[0]), EDGE_TOLERANCE * (p.high - p.low)) for p, h in zip(parameters, holding, strict=True)]
    )

    def at(x) -> float:
        """The training distance at ``x``: read back if tried, else measured."""
        hit = next((t for t in tried if np.array_equal(t[0], x)), None)
        if hit is None:
            distance(x)
            hit = tried[-1]
        return float(hit[1])

    def holds(x) -> bool:
        distance(x)
        return bool(tried[-1][2])

    d0 = at(best)

    curvature = np.zeros((d, d))
    for k in range(d):
        edges = []
        for edge in holding[k]:
            x = best.copy()
            x[k] = edge
            z = (edge - best[k]) / half[k]
            dist = at(x)
            if z != 0.0 and np.isfinite(dist):
                edges.append((dist - d0) / z**2)
        curvature[k, k] = max(float(np.mean(edges)) if edges else 0.0, 0.0)
    for k in range(d):
        for m in range(k + 1, d):
            x = best.copy()
            x[k] += half[k] / np.sqrt(2)
            x[m] += half[m] / np.sqrt(2)
            x = np.clip(x, low, high)
            zk, zm = (x[k] - best[k]) / half[k], (x[m] - best[m]) / half[m]
            dist = at(x)
            if zk != 0.0 and zm != 0.0 and np.isfinite(dist):
                rest = dist - d0 - curvature[k, k] * zk**2 - curvature[m, m] * zm**2
                curvature[k, m] = curvature[m, k] = rest / (2 * zk * zm)
    w, vectors = np.linalg.eigh(curvature)
    w = np.maximum(w, 1e-9 * max(float(w.max()), 1.0))  # a flat or saddle direction: bounded by the box
    inverse = (vectors / w) @ vectors.T
    tol = EDGE_TOLERANCE * (parameters[i].high - parameters[i].low)
    for side in (-1.0, 1.0):
        u = side * inverse[:, i] * half  # in the parameters' own units
        if not np.all(np.isfinite(u)) or u[i] * side <= 0:
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(u > 0, (high - best) / u, np.where(u < 0, (low - best) / u, np.inf))
        t_out = float(np.min(room))  # the ray leaves the bounds there
        if not np.isfinite(t_out) or holds(best + t_out * u):
            continue
        t_in = 0.0
        while abs(t_out - t_in) * abs(u[i]) > tol:
            t = 0.5 * (t_in + t_out)
            if holds(best + t * u):
                t_in = t
            else:
                t_out = t
    good = [v[i] for v, _, ok, _ in tried if ok]
    return float(min(good)), float(max(good))


def _search(distance, parameters: tuple[Parameter, ...], grid: int | None) -> np.ndarray:
    """A grid over the bounds, then a bounded local refinement from its best point; the best value tried."""
    d = len(parameters)
    n = grid or {1: 9, 2: 5}.get(d, 3)
    axes = [np.linspace(p.low, p.high, n) for p in parameters]
    points = np.array(np.meshgrid(*axes, indexing="ij")).reshape(d, -1).T
    scores = np.array([distance(x) for x in points])
    start = points[int(np.argmin(scores))]
    if d == 1:
        step = (parameters[0].high - parameters[0].low) / (n - 1)
        lo, hi = max(parameters[0].low, start[0] - step), min(parameters[0].high, start[0] + step)
        res = minimize_scalar(lambda x: distance([x]), bounds=(lo, hi), method="bounded", options={"xatol": step / 50})
        x = np.array([res.x])
    else:
        res = minimize(
            distance,
            start,
            method="Powell",
            bounds=[(p.low, p.high) for p in parameters],
            options={"maxfev": 20 * d, "xtol": 1e-3},
        )
        x = np.asarray(res.x)
    return x if res.fun <= float(scores.min()) else start
