"""``microwalk``: simulate, sweep and manage bags from the command line.

Every error a user can cause ends in one line on stderr naming what was wrong and what
is allowed, and exit code 2; never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

DRIVE_OPTIONS = ("--amplitude", "--offset", "--frequency", "--duty", "phase")
SURFACE_HELP = "ground surface: a name from config/surfaces.yaml (wood, metal) or FILE.yaml:NAME from your own file"


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2 (argparse's own convention)
        raise CliError(message)


def _number(name: str, strict: bool):
    """argparse type: a finite number > 0 (``strict``) or >= 0, with a message naming the option."""
    bound = "> 0" if strict else ">= 0"

    def conv(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        ok = value > 0 if strict else value >= 0
        if not ok or value == float("inf"):
            raise argparse.ArgumentTypeError(f"{name} must be a finite number {bound}, got {text}")
        return value

    return conv


MAX_VARIANTS = 10_000  # Monte Carlo leg variants: the mean's error is 1 % of the spread; more is a typo


def _integer(name: str, minimum: int, maximum: int | None = None):
    """argparse type: an integer >= ``minimum`` (and <= ``maximum``), with a message naming the option."""
    allowed = f">= {minimum}" if maximum is None else f"from {minimum} to {maximum}"

    def conv(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer {allowed}, got {text!r}") from None
        if value < minimum or (maximum is not None and value > maximum):
            raise argparse.ArgumentTypeError(f"{name} must be an integer {allowed}, got {value}")
        return value

    return conv


_CREATED: list[Path] = []  # the directories ``_output_dir`` made, the deepest last: removed if a run leaves them empty


def _output_dir(path: Path, what: str, empty: bool = False) -> None:
    """Create ``--out`` before any work is done, so that a bad one costs no run."""
    if empty and path.is_dir() and any(path.iterdir()):
        raise CliError(f"--out {path}: {what} exists and is not empty")
    missing = [p for p in (path, *path.parents) if not p.exists()][::-1]
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"--out {path}: cannot create {what} ({exc.strerror or exc})") from None
    _CREATED.extend(missing)


def _remove_empty_created() -> None:
    """After a failed or interrupted run: the output directories it made and left empty go again."""
    while _CREATED:
        with contextlib.suppress(OSError):  # not empty, or gone: leave it
            _CREATED.pop().rmdir()


def _output_file(path: Path, option: str = "--out") -> None:
    """Check that ``option``'s file can be written before any work is done."""
    if path.is_dir():
        raise CliError(f"{option} {path}: is a directory; give a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"{option} {path}: cannot create its directory ({exc.strerror or exc})") from None
    existed = path.exists()
    try:
        with open(path, "a"):
            pass
    except OSError as exc:
        raise CliError(f"{option} {path}: cannot write ({exc.strerror or exc})") from None
    if not existed:
        path.unlink()


def _positive(name: str):
    return _number(name, strict=True)


def _time_step(text: str) -> float:
    """argparse type of ``--dt``: a step the model takes (:func:`~microwalk_ros.core.robot.time_step_error`)."""
    from ..core.robot import time_step_error

    value = _positive("--dt")(text)
    problem = time_step_error(value)
    if problem:
        raise argparse.ArgumentTypeError(f"--dt {problem}")
    return value


def _nonnegative(name: str):
    return _number(name, strict=False)


def _add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", default="proto_80mm", help="robot config name or path to a robot YAML")
    p.add_argument("--surface", default="wood", help=SURFACE_HELP)
    p.add_argument(
        "--payload-ratio", type=_positive("--payload-ratio"), default=1.0, help="total mass over robot mass (>= 1)"
    )
    p.add_argument(
        "--gait", default="tripod", help="leg phasing: tripod (the paper's, legs 1-3-5 against 2-4-6) or in_phase"
    )
    p.add_argument("--offset", type=float, default=0.0, help="square-wave offset (V)")
    p.add_argument("--duty", type=_positive("--duty"), default=0.5, help="square-wave duty in (0, 1)")
    p.add_argument("--duration", type=_positive("--duration"), default=5.0, help="simulated seconds (> 0)")
    p.add_argument(
        "--transient", type=_nonnegative("--transient"), default=0.5, help="seconds discarded by the summary"
    )
    p.add_argument(
        "--dt",
        type=_time_step,
        default=None,
        help="time step (s); default: the longest the robot config says is converged for each drive",
    )
    p.add_argument("--modes", type=_integer("--modes", 1, 8), default=2, help="vibration modes per leg (1-8)")
    p.add_argument(
        "--dofs",
        choices=("5dof", "3dof", "vertical", "held"),
        default="5dof",
        help="body degrees of freedom (vertical: up and down only, as Table 4's trapped robot)",
    )
    p.add_argument(
        "--effect",
        action="append",
        default=[],
        help="add an unmodelled effect: NAME:param=value,... or module:Class:param=value,... (repeatable)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="microwalk", description="Legged piezoelectric microrobot simulator (Qu, Teeple & Oldham model)."
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_simulate(sub)
    _add_sweep(sub)
    _add_sensitivity(sub)
    _add_diagnose(sub)
    _add_predict(sub)
    _add_benchmark(sub)
    _add_robot(sub)
    _add_facts(sub)
    _add_identify(sub)
    _add_figures(sub)
    _add_compile(sub)
    _add_bag(sub)
    return parser


def _add_simulate(sub) -> None:
    sim = sub.add_parser("simulate", help="run one condition and print its summary")
    _add_run_options(sim)
    sim.add_argument(
        "--frequency",
        type=_positive("--frequency"),
        default=None,
        help="drive frequency (Hz); default: the robot's nominal",
    )
    sim.add_argument(
        "--amplitude",
        type=_nonnegative("--amplitude"),
        default=None,
        help="square-wave amplitude (V); default: nominal",
    )
    sim.add_argument(
        "--seed", type=_integer("--seed", 0), default=None, help="draw one Monte Carlo leg variant with this seed"
    )
    sim.add_argument("--out", type=Path, default=None, help="write the run as a rosbag2 MCAP bag directory")
    sim.add_argument(
        "--plot",
        type=Path,
        default=None,
        help="draw the last drive periods (foot heights, gait diagram, body z and pitch, foot paths): .png, .pdf, .svg",
    )
    sim.add_argument("--sample-rate", type=_positive("--sample-rate"), default=1000.0, help="bag sample rate (Hz)")
    sim.add_argument("--json", action="store_true", help="print the summary as JSON")


def _add_sweep(sub) -> None:
    sw = sub.add_parser("sweep", help="grid of conditions with Monte Carlo leg variation")
    _add_run_options(sw)
    sw.add_argument("--frequency", type=_positive("--frequency"), default=None)
    sw.add_argument("--amplitude", type=_nonnegative("--amplitude"), default=None)
    sw.add_argument(
        "--vary",
        action="append",
        default=[],
        required=True,
        help="NAME=START:STOP:STEP or NAME=V1,V2 (frequency, amplitude, payload_ratio, offset, duty, cof, cor)",
    )
    sw.add_argument(
        "--mc",
        type=_integer("--mc", 0, MAX_VARIANTS),
        default=10,
        help="Monte Carlo leg variants per condition (0: nominal only)",
    )
    sw.add_argument("--seed", type=_integer("--seed", 0), default=0)
    sw.add_argument(
        "--workers", type=_integer("--workers", 1, 1024), default=None, help="processes (default: all cores)"
    )
    sw.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on the Dask distributed scheduler at ADDRESS (tcp://host:8786; default: $MICROWALK_SCHEDULER, "
        "else local processes)",
    )
    sw.add_argument("--out", type=Path, required=True, help="directory for sweep.csv and sweep.png")
    sw.add_argument(
        "--no-cache", action="store_true", help="simulate every run, neither reading nor keeping the result cache"
    )


def _add_sensitivity(sub) -> None:
    se = sub.add_parser("sensitivity", help="Sobol indices of the summaries over parameter ranges")
    _add_run_options(se)
    se.add_argument("--frequency", type=_positive("--frequency"), default=None)
    se.add_argument("--amplitude", type=_nonnegative("--amplitude"), default=None)
    se.add_argument(
        "--param",
        action="append",
        default=[],
        help="NAME=LOW:HIGH (repeatable): stiffness, damping, gain, clearance (relative to the robot's), drag "
        "(kg/m), cof, cor, frequency (Hz), amplitude (V), payload_ratio; default: stiffness=0.9:1.1, "
        "damping=0.8:1.2, gain=0.8:1.2, cof=0.1:0.6, cor=0.3:0.9",
    )
    se.add_argument(
        "--samples",
        type=_integer("--samples", 2, 2**20),
        default=64,
        help="base samples N, a power of 2 (N (D + 2) runs)",
    )
    se.add_argument("--seed", type=_integer("--seed", 0), default=0)
    se.add_argument(
        "--workers", type=_integer("--workers", 1, 1024), default=None, help="processes (default: all cores)"
    )
    se.add_argument("--scheduler", default=None, metavar="ADDRESS", help="as for sweep: a Dask scheduler")
    se.add_argument("--out", type=Path, required=True, help="directory for sensitivity.csv, samples.csv, the plot")
    se.add_argument(
        "--no-cache", action="store_true", help="simulate every run, neither reading nor keeping the result cache"
    )


def _add_diagnose(sub) -> None:
    dg = sub.add_parser("diagnose", help="locate and attribute the sim-to-real gap of a measurement set")
    dg.add_argument("set", type=Path, help="measurement set directory (manifest.yaml, conditions.csv)")
    dg.add_argument("--out", type=Path, required=True, help="directory for report.json, report.md, plots, model.yaml")
    dg.add_argument(
        "--no-cache", action="store_true", help="simulate every run, neither reading nor keeping the result cache"
    )
    dg.add_argument(
        "--effect",
        action="append",
        default=[],
        help="candidate effects (default: all built-in); module:Class adds a user-defined one",
    )
    dg.add_argument(
        "--mc",
        type=_integer("--mc", 2, MAX_VARIANTS),
        default=None,
        help="Monte Carlo leg variants for the gap (>= 2; default: 12, 24, then 48 until its chi-square settles)",
    )
    dg.add_argument("--seed", type=_integer("--seed", 0), default=0)
    dg.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the fits side by side on the Dask scheduler at ADDRESS (default: $MICROWALK_SCHEDULER, "
        "else one after another here, each on every core)",
    )
    dg.add_argument(
        "--converged-fits",
        action="store_true",
        help="fit at the gap's time step and averaging window (about 2x slower; default: a coarser step and "
        "a shorter window, corrected by the nominal robot)",
    )


def _add_predict(sub) -> None:
    pr = sub.add_parser("predict", help="predict speeds of a (corrected) model at new conditions")
    pr.add_argument("--model", required=True, help="model.yaml from diagnose, or a robot config name/path")
    pr.add_argument("--conditions", type=Path, required=True, help="CSV with frequency_hz, amplitude_v, ... columns")
    pr.add_argument("--out", type=Path, required=True, help="CSV with predicted mean and spread")
    pr.add_argument(
        "--mc", type=_integer("--mc", 2, MAX_VARIANTS), default=8, help="Monte Carlo leg variants per condition (>= 2)"
    )
    pr.add_argument(
        "--surface", default=None, help="surface for rows naming none (default: the model's, from its set; else wood)"
    )
    pr.add_argument("--seed", type=_integer("--seed", 0), default=0)


def _add_benchmark(sub) -> None:
    bm = sub.add_parser("diagnose-benchmark", help="blind benchmark of diagnose on sets with hidden effects")
    bm.add_argument(
        "--sets",
        type=_integer("--sets", 1, 10_000),
        default=21,
        help="measurement sets (cycling through the effects, then none)",
    )
    bm.add_argument("--seed", type=_integer("--seed", 0), default=0)
    bm.add_argument(
        "--kind",
        choices=("same", "other"),
        default="same",
        help="same: hidden effects of the library's own forms (default); other: mechanisms in forms of their own "
        "and effects outside the library, on paper-sized sets with withheld conditions (docs/diagnosis.md)",
    )
    bm.add_argument("--conditions", type=int, default=30, choices=(12, 30), help="conditions per set (--kind same)")
    bm.add_argument("--out", type=Path, required=True)
    bm.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="diagnose the sets side by side on the Dask scheduler at ADDRESS (default: $MICROWALK_SCHEDULER, "
        "else one after another here)",
    )


def _add_robot(sub) -> None:
    rb = sub.add_parser("robot", help="the data sheet of a robot: what the model derives from its config")
    rb.add_argument("robot", help="a config name (proto_80mm, ...) or the path of a robot YAML")
    rb.add_argument("--modes", type=_integer("--modes", 1, 8), default=2, help="vibration modes per leg (1-8)")
    rb.add_argument("--surface", default="wood", help=SURFACE_HELP + "; the robot rests on it")
    rb.add_argument("--json", action="store_true", help="print the data sheet as JSON")


def _add_facts(sub) -> None:
    fa = sub.add_parser("facts", help="the paper's stated results checked on the model: trained or predicted, holds")
    fa.add_argument("--robot", action="append", default=None, help="only the checks stated for this robot (repeatable)")
    fa.add_argument("--check", action="append", default=None, help="only this check (repeatable; see the full table)")
    fa.add_argument("--json", action="store_true", help="print the table as JSON")


def _add_identify(sub) -> None:
    idf = sub.add_parser(
        "identify", help="fit unstated robot parameters on named paper checks; every other check is a prediction"
    )
    idf.add_argument("robot", help="a config name (proto_80mm, ...) or the path of a robot YAML")
    idf.add_argument(
        "--param",
        action="append",
        required=True,
        help="PATH=LOW:HIGH: a {value, unit} entry of the robot YAML and its physical bounds, in the entry's unit "
        "(e.g. legs.forward_frequency_ratio=1.0:1.75), or PATH alone to search the entry's own bounds "
        "(repeatable, up to 3)",
    )
    idf.add_argument("--train", action="append", required=True, help="a check with a target range to fit (repeatable)")
    idf.add_argument(
        "--predict", action="append", default=None, help="only these held-out checks (default: all of the robot's)"
    )
    idf.add_argument("--grid", type=_integer("--grid", 2, 100), default=None, help="grid points per parameter")
    idf.add_argument("--out", type=Path, default=None, help="write the identified robot YAML here")
    idf.add_argument("--json", action="store_true", help="print the result as JSON")


def _add_figures(sub) -> None:
    fg = sub.add_parser("figures", help="the paper's simulation figures and a page with every check (index.html)")
    fg.add_argument("--out", type=Path, required=True, help="directory for the images and index.html")
    fg.add_argument(
        "--mc", type=_integer("--mc", 0, MAX_VARIANTS), default=9, help="Monte Carlo leg variants (the paper: ten runs)"
    )
    fg.add_argument("--seed", type=_integer("--seed", 0), default=0, help="seed of the leg variants")
    fg.add_argument(
        "--duration", type=_positive("--duration"), default=3.0, help="simulated seconds per run (0.5 s is a transient)"
    )
    fg.add_argument("--no-checks", action="store_true", help="leave the table of the paper's checks out")


def _add_compile(sub) -> None:
    cp = sub.add_parser("compile", help="compile the model's kernels now (minutes once after an install)")
    cp.add_argument("--robot", default="proto_80mm", help="robot config name or path to a robot YAML")
    cp.add_argument("--batch", action="store_true", help="also the parallel batch kernel of sweep and diagnose")


def _add_bag(sub) -> None:
    bag = sub.add_parser("bag", help="inspect or repair rosbag2 MCAP bags")
    bag_sub = bag.add_subparsers(dest="bag_command", required=True, parser_class=_Parser)
    info = bag_sub.add_parser("info", help="topics and message counts")
    info.add_argument("bag", type=Path)
    rep = bag_sub.add_parser("repair", help="rewrite a bag whose recorder was killed into a readable bag")
    rep.add_argument("bag", type=Path)
    rep.add_argument("--out", type=Path, default=None, help="write here instead of replacing the bag")


def _load(args):
    from ..io.config import load_robot, surface

    cfg = load_robot(args.robot)
    surface(args.surface)  # validate early, with the list of known surfaces
    if not 0 < args.duty < 1:
        raise CliError(f"--duty must be in (0, 1), got {args.duty}")
    if args.payload_ratio < 1:
        raise CliError(f"--payload-ratio must be >= 1 (total mass over robot mass), got {args.payload_ratio}")
    if args.transient >= args.duration:
        raise CliError(f"--transient ({args.transient} s) must be shorter than --duration ({args.duration} s)")
    return cfg


def _condition(args, cfg, frequency_option: str = "--frequency"):
    from ..core.actuation import GAITS, SquareWave, resolution_error
    from ..studies.experiment import Condition, Numerics

    if args.gait not in GAITS:
        raise CliError(f"--gait must be one of {', '.join(GAITS)}, got {args.gait!r}")
    from ..ros.commands import DEFAULT_MAX_VOLTAGE_V, CommandError, Limits, check_square

    freq = args.frequency if args.frequency is not None else cfg.nominal_frequency_hz
    amp = args.amplitude if args.amplitude is not None else cfg.nominal_amplitude_v
    dt = args.dt or cfg.fast_step_s(freq)
    problem = resolution_error(SquareWave, freq, dt)
    if problem:
        raise CliError(f"{frequency_option} {problem}; lower --dt")
    try:  # the simulator node's own check of a drive, so both accept the same
        check_square(amp, args.offset, freq, args.duty, 0.0, Limits(DEFAULT_MAX_VOLTAGE_V, dt), "cli", DRIVE_OPTIONS)
    except CommandError as exc:
        raise CliError(str(exc).removeprefix("cli: ")) from None
    cond = Condition(freq, amp, args.surface, args.payload_ratio, args.offset, args.duty, gait=args.gait)
    num = Numerics(args.duration, args.transient, dt, args.modes, args.dofs, True)
    return cond, num


def _effects(specs: list[str]) -> list:
    from ..studies.effects import parse_effect

    return [parse_effect(s) for s in specs]


def cmd_simulate(args) -> int:
    from ..core.simulation import Trajectory
    from ..io.bag import bag_sampling, step_dividing
    from ..studies.conditions import simulate, variants

    cfg = _load(args)
    cond, num = _condition(args, cfg)
    if not args.dt:  # the fast step, shortened to divide the bag's sample period exactly
        num = replace(num, time_step_s=step_dividing(num.time_step_s, args.sample_rate))
    robot = variants(cfg, 1, args.seed)[0] if args.seed is not None else None
    effects = _effects(args.effect)
    if args.out is not None:
        _output_dir(args.out, "the bag directory", empty=True)
    if args.plot is not None:
        if args.plot.suffix.lower() not in (".png", ".pdf", ".svg"):
            raise CliError(f"--plot {args.plot}: give a .png, .pdf or .svg file")
        _output_file(args.plot, "--plot")
    every, decimate = bag_sampling(args.sample_rate, num.time_step_s, cond.frequency_hz)
    Trajectory.check_fits(round(num.duration_s / (every * num.time_step_s)), cfg.params.n_legs)  # before compiling
    _ensure_compiled(args)
    t0 = time.perf_counter()
    summary, traj = simulate(cfg, cond, num, robot, sample_rate_hz=1.0 / (every * num.time_step_s), effects=effects)
    wall = time.perf_counter() - t0
    if args.json:
        print(json.dumps(summary.as_dict() | {"wall_s": wall}, indent=2))
    else:
        s = summary
        print(
            f"robot {cfg.params.name}  {cond.gait} {cond.frequency_hz:g} Hz  {cond.amplitude_v:g} V  {cond.surface}  "
            f"payload x{cond.payload_ratio:g}  {num.duration_s:g} s "
            f"({num.dofs}, {num.n_modes} modes, dt {num.time_step_s:g} s"
            + ("" if args.dt else ": the longest converged for this drive; --dt to choose")
            + ")"
        )
        print(f"forward velocity    {s.forward_velocity_mm_s:8.3f} mm/s")
        print(f"heading change      {s.heading_change_rad:8.4f} rad")
        print(f"foot z amplitude    {' '.join(f'{a:6.1f}' for a in s.foot_z_amplitude_um)} um")
        print(f"contact duty        {' '.join(f'{a:6.2f}' for a in s.contact_duty)}")
        print(f"impacts per cycle   {' '.join(f'{a:6.2f}' for a in s.impacts_per_cycle)}")
        print(f"airborne fraction   {s.airborne_fraction:8.3f}")
        print(f"body z first peak   {s.body_z_first_peak_hz:8.1f} Hz (dominant {s.body_z_dominant_hz:.1f} Hz)")
        print(f"max penetration     {s.max_penetration_um:8.3f} um")
        print(f"wall time           {wall:8.2f} s (real-time factor {num.duration_s / wall:.1f})")
    if args.plot is not None:
        from ..studies.run_plot import plot_run

        title = (
            f"{cfg.params.name}, {cond.gait} {cond.frequency_hz:g} Hz {cond.amplitude_v:g} V on {cond.surface}: "
            f"{summary.forward_velocity_mm_s:.3g} mm/s forward"
        )
        plot_run(traj, cond.frequency_hz, args.plot, title)
        if not args.json:
            print(f"plot written to {args.plot}")
    if args.out is not None:
        from ..io.bag import BagWriter
        from ..ros.messages import SampleConverter, write_trajectory_bag

        sub = traj.decimated(decimate)
        conv = SampleConverter(cfg.params.n_legs, float(-cfg.params.foot_position_m[0, 2]), cfg.params.foot_position_m)
        with BagWriter(args.out) as bag:
            counts = write_trajectory_bag(bag, sub, conv, cond.frequency_hz)
        print(f"bag written to {args.out} ({sum(counts.values())} messages on {len(counts)} topics)")
    return 0


def _runner(args):
    """The executor of a many-run command: local processes, or the Dask scheduler named."""
    from ..studies.executor import ExecutorError, choose_executor

    try:
        runner = choose_executor(getattr(args, "workers", None), args.scheduler)
    except ExecutorError as exc:
        raise CliError(str(exc)) from None
    print(f"microwalk: running on {runner.describe()}", file=sys.stderr)
    return runner


def cmd_sweep(args) -> int:
    from ..studies.conditions import refused, unresolved
    from ..studies.experiment import time_step
    from ..studies.sweep import SweepInterrupted, grid, parse_range, plot, point, run_sweep, write_csv

    cfg = _load(args)
    ranges = [parse_range(v) for v in args.vary]
    if args.frequency is None and any(n == "frequency" for n, _ in ranges):
        args.frequency = float(max(max(v) for n, v in ranges if n == "frequency"))
    base, num = _condition(args, cfg)
    num = replace(num, time_step_s=args.dt, fast=True)  # without --dt: each condition's own step
    conds = grid(base, ranges)
    for _, problem in unresolved(cfg, conds, num)[:1]:
        raise CliError(f"--vary frequency up to {problem}")
    effects = _effects(args.effect)
    for i, problem in refused(cfg, conds, num, effects)[:1]:
        raise CliError(f"--vary: {point(conds[i], [n for n, _ in ranges])}: {problem}")
    steps = [time_step(cfg, c, num) for c in conds]
    _output_dir(args.out, "the sweep directory")
    if not args.dt:
        print(
            f"microwalk: time step {1e6 * min(steps):.3g} to {1e6 * max(steps):.3g} us, the longest converged "
            "for each drive (--dt to choose)",
            file=sys.stderr,
        )
    _ensure_compiled(args)
    runner = _runner(args)
    try:
        rows = run_sweep(
            cfg,
            conds,
            num,
            args.mc,
            args.seed,
            progress=True,
            effects=effects,
            runner=runner,
            cache=not args.no_cache,
        )
    except SweepInterrupted as stop:  # keep what is done
        write_csv(stop.rows, args.out / "sweep.csv")
        print(f"microwalk: {stop}; their results -> {args.out / 'sweep.csv'}", file=sys.stderr)
        return 130
    finally:
        runner.close()
    write_csv(rows, args.out / "sweep.csv")
    ground = "surfaces varied" if any(n == "surface" for n, _ in ranges) else args.surface
    plot(
        rows,
        [n for n, _ in ranges],
        args.out / "sweep.png",
        f"{cfg.params.name} on {ground}, " + (f"{args.mc} leg variants" if args.mc else "nominal legs"),
    )
    robots = f"{args.mc} Monte Carlo leg variants" if args.mc > 0 else "the nominal robot only (--mc 0)"
    print(f"{len(rows)} conditions x {robots} -> {args.out / 'sweep.csv'}, {args.out / 'sweep.png'}")
    return 0


def cmd_sensitivity(args) -> int:
    from ..studies import sensitivity

    cfg = _load(args)
    try:
        ranges = dict(sensitivity.parse_parameter(p) for p in args.param) or dict(sensitivity.DEFAULT_RANGES)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if args.param and len(ranges) != len(args.param):
        raise CliError("--param names a parameter twice")
    if args.samples & (args.samples - 1):
        raise CliError(f"--samples must be a power of 2, got {args.samples}")
    if "frequency" in ranges:
        args.frequency = ranges["frequency"][1]  # checked, and stepped, at the fastest drive
    base, num = _condition(args, cfg, "--param frequency up to" if "frequency" in ranges else "--frequency")
    num = replace(num, time_step_s=args.dt or (num.time_step_s if "frequency" in ranges else None), fast=True)
    _output_dir(args.out, "the sensitivity directory")
    _ensure_compiled(args)
    runner = _runner(args)
    print(
        f"microwalk: {args.samples * (len(ranges) + 2)} runs ({args.samples} x {len(ranges) + 2}) "
        f"of {num.duration_s:g} s",
        file=sys.stderr,
    )
    try:
        study = sensitivity.run_sensitivity(
            cfg, base, num, ranges, args.samples, args.seed, runner, _effects(args.effect), True, not args.no_cache
        )
    finally:
        runner.close()
    sensitivity.write_csv(study, args.out)
    title = f"{cfg.params.name}, {base.frequency_hz:g} Hz {base.amplitude_v:g} V on {base.surface}, N = {args.samples}"
    sensitivity.plot(study, args.out / "sensitivity.png", title)
    for ind in study.indices:
        if ind.output == "forward_velocity_mm_s":
            print("forward velocity: Sobol indices with 95 % confidence")
            print(f"  {'parameter':12s} {'range':>17s} {'S1':>15s} {'ST':>15s}")
            for k, name in enumerate(ind.parameters):
                low, high = ranges[name]
                print(
                    f"  {name:12s} {low:8.3g}-{high:<8.3g} {ind.s1[k]:7.3f} +-{ind.s1_conf[k]:5.3f} "
                    f"{ind.st[k]:7.3f} +-{ind.st_conf[k]:5.3f}"
                )
    print(f"-> {args.out / 'sensitivity.csv'}, {args.out / 'samples.csv'}, {args.out / 'sensitivity.png'}")
    return 0


def cmd_bag(args) -> int:
    from ..io.bag import info, metadata_disagreements, repair

    if args.bag_command == "repair":
        counts = repair(args.bag, args.out)
        print(f"repaired {args.out or args.bag}: {sum(counts.values())} messages kept on {len(counts)} topics")
        return 0
    print(format_info(info(args.bag)))
    for problem in metadata_disagreements(args.bag):
        print(f"microwalk: warning: {problem}", file=sys.stderr)
    return 0


def format_info(bag) -> str:
    """A bag's summary in the layout of ``ros2 bag info``."""
    from datetime import datetime

    def when(ns: int) -> str:
        return f"{datetime.fromtimestamp(ns * 1e-9).strftime('%b %d %Y %H:%M:%S.%f')[:-3]} ({ns * 1e-9:.9f})"

    size = bag.size_bytes
    unit = next(((size / 1024**k, u) for k, u in ((3, "GiB"), (2, "MiB"), (1, "KiB")) if size >= 1024**k), (size, "B"))
    lines = [
        f"Files:             {bag.files[0].name}",
        *[f"                   {f.name}" for f in bag.files[1:]],
        f"Bag size:          {unit[0]:.1f} {unit[1]}",
        f"Storage id:        {bag.storage}",
        f"Duration:          {bag.duration_s:.9f}s",
        f"Start:             {when(bag.start_ns)}",
        f"End:               {when(bag.end_ns)}",
        f"Messages:          {bag.message_count}",
    ]
    for i, t in enumerate(bag.topics):
        qos = t.qos[0] if t.qos else {}
        profile = f"{qos.get('reliability', '?')}, {qos.get('durability', '?')}, depth {qos.get('depth', '?')}"
        head = "Topic information: " if i == 0 else "                   "
        lines.append(
            f"{head}Topic: {t.name} | Type: {t.type} | Count: {t.count} | "
            f"Serialization Format: {t.serialization_format} | QoS: {profile}"
        )
    return "\n".join(lines)


def cmd_diagnose(args) -> int:
    from ..diagnosis import report
    from ..diagnosis.diagnose import DiagnosisSettings, diagnose
    from ..diagnosis.measurements import load
    from ..studies.effects import BUILTIN, resolve
    from ..studies.executor import SCHEDULER_ENV

    mset = load(args.set)
    effects = [resolve(e) for e in args.effect] if args.effect else [cls() for cls in BUILTIN.values()]
    _output_dir(args.out, "the report directory")
    _ensure_compiled(argparse.Namespace(robot=mset.robot), batch=True)
    settings = DiagnosisSettings(mc=args.mc, seed=args.seed, cache=not args.no_cache)
    if args.converged_fits:  # no correction between numerics: a check of the default's shortcut
        settings = replace(settings, fit_step_factor=1.0, fit_average_s=None)
    runner = _runner(args) if (args.scheduler or os.environ.get(SCHEDULER_ENV)) else None
    try:
        rep = diagnose(mset, effects, settings, lambda m: print(f"diagnose: {m}", file=sys.stderr), runner)
    finally:
        if runner is not None:
            runner.close()
    v = rep["verdict"]
    try:
        report.write(rep, args.out)
    except OSError as exc:  # the fits took minutes: say what they found
        raise CliError(f"{exc}; the verdict was {v['effect']} ({v['reason']})") from None
    sig = "significant" if rep["gap"]["significant"] else "not significant"
    directed = rep["gap"]["directed"]
    best = "" if directed is None else f"; best effect {directed['effect']}: p = {directed['p_value']:.3g}"
    print(f"gap: rmse {rep['gap']['rmse_mm_s']:.3f} mm/s, {sig} (p = {rep['gap']['p_value']:.3g}{best})")
    if rep["where"]:
        w = rep["where"][0]
        print(f"where: {w['region']} holds {100 * w['share']:.0f} % of the squared gap")
    for e in rep["effects"][:3]:
        print(f"  {e['name']:20s} held-out shrink {100 * e['heldout_shrink']:5.1f} %  {e['params']}")
    print(f"verdict: {v['effect']} ({v['reason']}); report in {args.out}")
    return 0


def cmd_predict(args) -> int:
    from ..diagnosis.predict import corrected_model, predict
    from ..diagnosis.report import step_range

    model = corrected_model(args.model)

    def before_simulating() -> None:
        _output_file(args.out)
        _ensure_compiled(argparse.Namespace(robot=model.robot), batch=True)

    prediction = predict(model, args.conditions, args.surface, args.mc, args.seed, before_simulating=before_simulating)
    prediction.write_csv(args.out)
    steps = step_range(prediction.time_steps_s)
    print(
        f"{len(prediction.rows)} conditions predicted by {model.robot} with {len(model.effects)} effect(s) "
        f"(surface {prediction.surface} where a row names none; each drive's converged step: {steps}) -> {args.out}"
    )
    return 0


def cmd_benchmark(args) -> int:
    from ..diagnosis.benchmark import run
    from ..studies.executor import SCHEDULER_ENV

    _output_dir(args.out, "the benchmark directory")
    runner = _runner(args) if (args.scheduler or os.environ.get(SCHEDULER_ENV)) else None
    try:
        res = run(
            args.out,
            args.sets,
            args.seed,
            args.conditions,
            progress=lambda m: print(f"benchmark: {m}", file=sys.stderr),
            runner=runner,
            kind=args.kind,
        )
    finally:
        if runner is not None:
            runner.close()
    if args.kind == "other":
        print(
            f"sets {res['sets']}: right {100 * res['right']:.0f} %, median withheld-condition shrink "
            f"{100 * res['median_withheld_shrink']:.0f} %, false alarms {res['false_alarms']} of "
            f"{res['sets_without_effect']}, slowest set {res['max_seconds_per_set']:.0f} s"
        )
        for p in res["per_set"]:
            print(
                f"  {p['set']}: truth {p['truth']:24s} expected {p['expected']:18s} verdict {p['verdict']:18s} "
                f"withheld shrink {100 * p['withheld_shrink']:4.0f} % {p['seconds']:.0f} s"
            )
        return 0
    print(
        f"sets {res['sets']}: named correctly {100 * res['named_correctly']:.0f} %, gap located "
        f"{100 * res['gap_located']:.0f} %, median held-out shrink {100 * res['median_heldout_shrink']:.0f} %, "
        f"false alarms {res['false_alarms']} of {res['sets_without_effect']}, "
        f"slowest set {res['max_seconds_per_set']:.0f} s"
    )
    for p in res["per_set"]:
        print(f"  {p['set']}: truth {p['truth']:18s} verdict {p['verdict']:18s} {p['seconds']:.0f} s")
    return 0


def cmd_compile(args) -> int:
    from ..core.simulation import COMPILE_NOTICE
    from ..io.config import load_robot
    from ..studies.conditions import compile_kernels

    cfg = load_robot(args.robot)
    print(f"microwalk: {COMPILE_NOTICE}", file=sys.stderr, flush=True)
    seconds = compile_kernels(cfg, batch=args.batch)
    print(f"microwalk: kernels ready in {seconds:.1f} s", file=sys.stderr)
    return 0


def _ensure_compiled(args, batch: bool = False) -> None:
    """Compile the kernels once the command's input is checked and before its work (and its
    timing) begins, saying so if that is slow (the first run after an install)."""
    from ..core.simulation import COMPILE_NOTICE
    from ..io.config import ConfigError, load_robot
    from ..studies.conditions import compile_kernels

    try:
        cfg = load_robot(getattr(args, "robot", None) or "proto_80mm")
    except ConfigError:
        return  # the command itself says what is wrong with its robot

    def notice() -> None:
        print(f"microwalk: {COMPILE_NOTICE}", file=sys.stderr, flush=True)

    compile_kernels(cfg, batch=batch, slow_notice=notice)


def _warning_line(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings (an unknown measurement column, say) as one line, like the errors."""
    print(f"microwalk: warning: {message}", file=sys.stderr)


def cmd_robot(args) -> int:
    import numpy as np

    from ..io.config import load_robot
    from ..studies.datasheet import datasheet

    cfg = load_robot(args.robot)
    _ensure_compiled(args)
    sheet = datasheet(cfg, args.modes, args.surface)
    if args.json:
        print(json.dumps({**sheet.as_dict(), "derivation": list(cfg.derivation)}, indent=2))
        return 0
    d = sheet
    modes = range(d.mode_frequency_hz.shape[1])
    print(
        f"robot {d.name}: {d.n_legs} legs, {1e3 * d.total_mass_kg:.4g} g "
        f"(chassis {1e3 * d.chassis_mass_kg:.4g} g, each leg {1e3 * d.leg_mass_kg:.4g} g)"
    )
    print(
        f"nominal drive {d.nominal_frequency_hz:g} Hz {d.nominal_amplitude_v:g} V, time step {d.time_step_s:g} s "
        f"({d.steps_per_period:.0f} steps per period)"
    )
    for line in cfg.derivation:
        print(f"derived: {line}")
    print(f"higher modes from {d.higher_modes}; effective masses from {d.effective_masses} (g, per mode):")
    for label, values in (
        ("modal", d.modal_mass_kg),
        ("pulse", d.pulse_mass_kg),
        ("participation", d.participation_mass_kg),
    ):
        print(f"  {label:14s}" + "".join(f"{1e3 * v:11.4g}" for v in values))
    head = "".join(f"  f{i + 1} Hz  zeta{i + 1}" for i in modes)
    print(f"leg{head}  gain m/s2/V   z/y   free um  peak um    at Hz  load um")
    for j in range(d.n_legs):
        cells = "".join(f"{d.mode_frequency_hz[j, i]:7.0f} {d.damping_ratio[j, i]:6.3f}" for i in modes)
        print(
            f"{j + 1:3d}{cells}  {d.actuator_gain_m_s2_per_v[j]:11.4g} {d.vertical_over_forward[j]:5.3g} "
            f"{1e6 * d.free_amplitude_m[j]:9.1f} {1e6 * d.resonant_amplitude_m[j]:8.1f} "
            f"{d.resonant_frequency_hz[j]:8.0f} {1e6 * d.load_deflection_m[j]:8.2f}"
        )
    if not np.array_equal(d.forward_mode_frequency_hz, d.mode_frequency_hz):  # legs that bend in two axes
        print("forward (y) bending modes, Hz (the vertical ones above times legs.forward_frequency_ratio):")
        for j in range(d.n_legs):
            print(f"{j + 1:3d}" + "".join(f"{d.forward_mode_frequency_hz[j, i]:7.0f}" for i in modes))
    if not np.allclose(d.actuation_vertical_over_forward, d.vertical_over_forward, rtol=1e-6):
        print(
            "actuation z/y giving the free z/y above (identified from actuator.vertical_over_forward): "
            + ", ".join(f"{v:.3g}" for v in d.actuation_vertical_over_forward)
        )
    if not np.all(d.mode_axes == 1.0):
        forward, vertical = (", ".join(f"{v:g}" for v in row) for row in d.mode_axes)
        print(f"mode drive relative to the leg's (legs.mode_axes): forward {forward}; vertical {vertical}")
    if np.any(d.principal_axis_tilt_rad):
        print(
            "principal bending axes turned from y and z (legs.principal_axis_tilt): "
            + ", ".join(f"{v:.3g}" for v in np.degrees(d.principal_axis_tilt_rad))
            + " deg: each family moves the foot along both axes"
        )
    print(
        f"z/y: a held leg's free foot, vertical over forward amplitude at its resonance; "
        f"free: a held leg's foot (half peak to peak) at the nominal drive; peak: at the nominal voltage at its own "
        f"resonance; load: the foot pushed up by the ground with the robot at rest on {args.surface}, "
        f"{d.feet_carrying} of {d.n_legs} feet carrying it"
    )
    return 0


def _print_outcomes(outcomes) -> None:
    import numpy as np

    for o in outcomes:
        value = np.asarray(o.value, dtype=float)
        shown = f"{float(value):.4g}" if value.ndim == 0 else np.array2string(value, precision=3, separator=", ")
        print(f"{'holds' if o.holds else 'MISSES':6s}  {o.role:9s}  {o.check.name}  [{o.check.robot}]")
        print(f"        paper: {o.check.claim}")
        print(f"        model: {' '.join(shown.split())}")


def cmd_facts(args) -> int:
    import json

    from ..studies.facts import CHECKS, evaluate

    names = args.check
    if names is None:
        names = [c.name for c in CHECKS.values() if args.robot is None or c.robot in args.robot]
    outcomes = evaluate(names)
    if args.json:
        print(json.dumps([o.as_dict() for o in outcomes], indent=1))
    else:
        _print_outcomes(outcomes)
        held = [o for o in outcomes if o.role == "predicted"]
        print(
            f"predicted: {sum(o.holds for o in held)} of {len(held)} hold; trained: "
            f"{sum(o.holds for o in outcomes if o.role == 'trained')} of {len(outcomes) - len(held)} hold"
        )
    return 0


def cmd_identify(args) -> int:
    import json

    from ..studies.identify import describe_interval, identify

    if args.out is not None:
        _output_file(args.out)
    result = identify(args.robot, args.param, args.train, args.predict, args.grid)
    if args.out is not None:
        args.out.write_text(
            f"# {result.robot}, identified by: microwalk identify {args.robot} "
            + " ".join(f"--param {p}" for p in args.param)
            + " "
            + " ".join(f"--train {t}" for t in args.train)
            + "\n"
            + result.config_text
        )
    if args.json:
        print(json.dumps(result.as_dict(), indent=1))
        return 0
    rows = (result.parameters, result.values, result.holding, result.also_holding, result.holding_jointly)
    for p, v, h, a, j in zip(*rows, strict=True):
        span = (
            f"; {describe_interval(p, h, len(result.parameters), a, j)}"
            if h
            else "; the training checks do not all hold at this value"
        )
        print(f"{p.path} = {v:.4g} (searched [{p.low:g}, {p.high:g}]{span})")
    print(
        f"{result.evaluations} evaluations; the training checks' distance from their ranges' middles "
        f"{result.distance:.3g}"
    )
    print("trained:")
    _print_outcomes(result.trained)
    print("predicted (held out):")
    _print_outcomes(result.predicted)
    held = result.predicted
    print(f"held-out checks holding: {sum(o.holds for o in held)} of {len(held)}")
    if args.out is not None:
        print(f"identified robot: {args.out}")
    return 0


def cmd_figures(args) -> int:
    from ..studies.figures import make_figures

    if not args.duration > 0.5:
        raise CliError(f"--duration must be over the 0.5 s transient, got {args.duration}")
    _output_dir(args.out, "the figures' directory")
    figures, outcomes = make_figures(args.out, args.mc, args.seed, args.duration, not args.no_checks)
    for f in figures:
        print(f"{args.out / f.file}: {f.title}")
    held = [o for o in outcomes if o.role == "predicted"]
    if outcomes:
        print(f"checks: {sum(o.holds for o in held)} of {len(held)} predicted hold")
    print(f"page: {args.out / 'index.html'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    import warnings

    from ..diagnosis.measurements import MeasurementError
    from ..io.bag import BagError
    from ..io.config import ConfigError

    shown = warnings.showwarning
    warnings.showwarning = _warning_line
    try:
        args = build_parser().parse_args(argv)
        handler = {
            "simulate": cmd_simulate,
            "sweep": cmd_sweep,
            "bag": cmd_bag,
            "diagnose": cmd_diagnose,
            "predict": cmd_predict,
            "diagnose-benchmark": cmd_benchmark,
            "robot": cmd_robot,
            "facts": cmd_facts,
            "identify": cmd_identify,
            "figures": cmd_figures,
            "sensitivity": cmd_sensitivity,
            "compile": cmd_compile,
        }[args.command]
        return handler(args)
    except BrokenPipeError:  # `microwalk robot ... | head`: the reader has all it wanted (before OSError)
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit
        return 0
    except (CliError, ConfigError, BagError, MeasurementError, ValueError, OSError) as exc:
        _remove_empty_created()
        print(f"microwalk: error: {exc}", file=sys.stderr)
        return 2
    except MemoryError as exc:  # an allocation no check foresaw: say so, without a traceback
        _remove_empty_created()
        print(f"microwalk: error: out of memory{': ' + str(exc) if str(exc) else ''}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        _remove_empty_created()
        print("microwalk: interrupted", file=sys.stderr)
        return 130
    finally:
        _CREATED.clear()
        warnings.showwarning = shown


if __name__ == "__main__":
    sys.exit(main())
