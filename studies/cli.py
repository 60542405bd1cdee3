"""The ``hydroid`` command line.

``hydroid`` with no arguments runs the main job on the embedded defaults: the study
``studies/examples/main.toml`` (:data:`MAIN_STUDY`) into ``results/main``, ending with where the report
is; ``hydroid summary`` prints the model summary.
``hydroid optimize ...`` finds an optimal gait; ``hydroid fmus build`` builds the actuator FMUs;
``hydroid study run FILE`` runs a study (``studies.study``) and ``hydroid study report DIR`` reports it.
Every failure is one line on stderr and an exit status (README, "Exit codes"): 1 a negative result (an
infeasible optimisation, a walk that stopped), 2 bad input, 3 an actuator FMU, 4 a results store, 5 the
system refused a file operation (disk full, permission denied: the line names the path), 130 interrupted
(Ctrl-C; what was finished is kept). Output folders are checked before any work (:mod:`studies.output_guard`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .study.threads import use_single_thread_defaults

use_single_thread_defaults()  # before numpy and JAX are imported (studies.study.threads: why, and measured)

from .gait.search import DEFAULT_HOPS, DEFAULT_STARTS  # noqa: E402
from .interrupts import raise_if_interrupted  # noqa: E402
from .output_guard import OPTIMIZE, PUBLISH, REPORT, STUDY, check_output  # noqa: E402
from .summary import model_summary  # noqa: E402

#: The main job's study: gait 2, the basic robot against the knee locked with storage, 3 speeds, IEHA walks.
MAIN_STUDY = Path(__file__).resolve().parent / "examples" / "main.toml"
MAIN_OUT = Path("results") / "main"
EXIT_INFEASIBLE = 1
EXIT_USAGE = 2
#: An actuator FMU that cannot be loaded or fails while it runs (multibody.errors.FMUError).
EXIT_FMU = 3
#: A results store or report that cannot be read or written (multibody.errors.StoreError).
EXIT_STORE = 4
#: The system refused a file operation (ENOSPC, EACCES, ...): an OSError, its path named.
EXIT_OS = 5
#: Stopped by Ctrl-C (what was finished is kept: a search's best so far, a study's finished units): the shell's
#: code for SIGINT.
EXIT_INTERRUPTED = 130
#: The largest --grid: 10 × the default grid's intervals. Beyond it one local solve takes minutes and the fine-grid
#: re-check multiplies that (OptimizerSettings.check_refinement).
MAX_GRID = 401


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def _positive_float(name: str):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be positive, got {text}")
        return value

    return parse


def _int_at_least(name: str, least: int, most: int | None = None):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if value < least:
            raise argparse.ArgumentTypeError(f"{name} must be ≥ {least}, got {value}")
        if most is not None and value > most:
            raise argparse.ArgumentTypeError(f"{name} must be ≤ {most}, got {value}")
        return value

    return parse


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hydroid", description="Energy-optimal walking gaits for the HYDROID biped.")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    sub.add_parser("summary", help="print the model summary: total mass, one inverse-dynamics evaluation")
    _add_optimize_parser(sub)
    _add_study_parser(sub)
    fmus = sub.add_parser("fmus", help="actuator FMUs")
    fmus_sub = fmus.add_subparsers(dest="fmus_command", parser_class=_Parser, required=True)
    fmus_sub.add_parser("build", help="build fmus/build/*.fmu from the C sources with gcc (make -C fmus)")
    from .fmus_command import add_parser as add_fmus_parser

    add_fmus_parser(fmus_sub)

    from .cosim_command import add_parser as add_cosim_parser

    add_cosim_parser(sub, _positive_float)
    return parser


def _add_optimize_parser(sub: argparse._SubParsersAction) -> None:
    """``hydroid optimize``: the problem (gait, speed, case, criterion) and the search budget."""
    from .gait.cases import CASES, JOINTS, MODES
    from .gait.criteria import objective_names
    from .gait.gaits import GAITS

    opt = sub.add_parser("optimize", help="optimise one step of gait 1, 2 or 3")
    opt.add_argument(
        "--gait",
        type=int,
        choices=tuple(GAITS),
        required=True,
        help=", ".join(f"{g.number} {g.name}" for g in GAITS.values()),
    )
    opt.add_argument("--speed", type=_positive_float("--speed"), required=True, help="walking speed (m/s)")
    opt.add_argument("--out", type=Path, required=True, help="directory for result.json and trajectory.csv")
    opt.add_argument("--case", default="A", choices=CASES)
    opt.add_argument(
        "--joint",
        choices=JOINTS,
        help="spring joint (B1, B2; gait 3 defaults: B1 ankle, B2 knee, B3 hip)",
    )
    opt.add_argument("--k", type=float, help="fixed spring stiffness (N·m/rad); optimised when omitted")
    opt.add_argument("--k-max", type=_positive_float("--k-max"), help="upper bound of an optimised stiffness")
    opt.add_argument("--knee-angle", type=float, help="fixed knee lock angle β in degrees (C2; optional for D)")
    opt.add_argument("--objective", default="torque", choices=objective_names())
    _add_search_arguments(opt)
    opt.add_argument(
        "--grid",
        type=_int_at_least("--grid", 5, MAX_GRID),
        default=41,
        help=f"samples of the optimisation grid (5 to {MAX_GRID})",
    )
    opt.add_argument("--json", action="store_true", help="print the result JSON instead of a summary")
    opt.add_argument(
        "--mode", type=int, choices=MODES, help="gait 3: spring activation mode (default B1 6, B2 3, B3 4)"
    )
    opt.add_argument(
        "--k-sweep",
        metavar="KMAX:N",
        help="gait 3, case A: re-evaluate the optimum with N stiffnesses in [0, KMAX] on --joint for modes 1-6 "
        "(or --mode), written to k_sweep.csv",
    )


def _add_search_arguments(opt: argparse.ArgumentParser) -> None:
    """The search budget of ``hydroid optimize`` (:class:`studies.gait.optimize.OptimizerSettings`)."""
    from .gait.optimize import DESIGNS

    search = opt.add_argument_group("search budget (the defaults reach the best known optima: README, Optimising)")
    search.add_argument(
        "--starts",
        type=_int_at_least("--starts", 1),
        help=f"starts: the default guess, then a space-filling design (default {DEFAULT_STARTS})",
    )
    search.add_argument(
        "--hops",
        type=_int_at_least("--hops", 0),
        help=f"basin hopping stops after this many hops in a row without improvement (default {DEFAULT_HOPS}; 0: none)",
    )
    search.add_argument(
        "--quick", action="store_true", help="one local solve from the default guess (--starts 1 --hops 0)"
    )
    search.add_argument(
        "--time-limit",
        type=_positive_float("--time-limit"),
        metavar="SECONDS",
        help="stop the search after this long with the best gait so far (status cut_short)",
    )
    search.add_argument(
        "--design",
        choices=DESIGNS,
        default="space-filling",
        help="the starts after the default guess: a Latin hypercube over the gait's physical quantities (default), "
        "or the plain multi-start of Gaussian variations of the default guess",
    )
    search.add_argument("--seed", type=_int_at_least("--seed", 0), default=0, help="seed of the design and the hops")
    search.add_argument(
        "--seed-from",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="one more start from the optimum saved in DIR (another case or speed of the same gait; repeatable)",
    )
    search.add_argument(
        "--continue-from",
        type=_positive_float("--continue-from"),
        action="append",
        default=[],
        metavar="SPEED",
        help="one more start: the search's optimum at SPEED (m/s), carried to --speed in 0.1 m/s steps (repeatable)",
    )


def _add_study_parser(sub: argparse._SubParsersAction) -> None:
    """``hydroid study run`` and ``hydroid study report``."""
    study = sub.add_parser("study", help="run and report studies (cases × speeds)")
    study_sub = study.add_subparsers(dest="study_command", parser_class=_Parser, required=True)
    run = study_sub.add_parser("run", help="run a study file; resumes from the results already in --out")
    run.add_argument("file", type=Path, help="the study file (TOML)")
    run.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="local worker processes")
    run.add_argument("--scheduler", help="a Dask scheduler address (tcp://host:8786): run the units there")
    run.add_argument("--out", type=Path, help="output directory (default results/<study name>)")
    run.add_argument("--quiet", action="store_true", help="no progress line")
    run.add_argument("--reduced", action="store_true", help="run the file's [reduced] variant (1 start, its speeds)")
    run.add_argument(
        "--seed",
        type=_int_at_least("--seed", 0),
        help="the search's seed instead of the file's (a replicate run into another --out, see study report)",
    )
    rep = study_sub.add_parser("report", help="rebuild the table, figures and report.md of a study directory")
    rep.add_argument("dir", type=Path, help="the study's output directory")
    rep.add_argument(
        "--publish",
        type=Path,
        metavar="DEST",
        help="also copy report.md, the figures and results.csv with their provenance into DEST "
        "(e.g. studies/reports/ch5-gait2)",
    )
    rep.add_argument(
        "--replicate",
        type=Path,
        metavar="DIR2",
        help="the same study run with another --seed: compare the two at every point and publish the lower",
    )


def _optimize(args: argparse.Namespace) -> int:
    from .gait.cases import DEFAULT_K_MAX, CaseOptions
    from .gait.gaits import GAITS
    from .gait.optimize import OptimizerSettings, optimize_gait
    from .gait.result import GaitResult

    knee = _knee_angle(args.knee_angle)
    joint = args.joint
    has_modes = GAITS[args.gait].spring_modes
    if has_modes and joint is None and args.case in ("B1", "B2"):
        joint = {"B1": "ankle", "B2": "knee"}[args.case]  # the thesis' gait-3 cases (§5.5)
    if not has_modes and (args.mode is not None or args.k_sweep is not None):
        raise ValueError("--mode and --k-sweep are gait-3 options")
    sweep = _k_sweep(args.k_sweep) if args.k_sweep is not None else None
    if sweep is not None and (args.case != "A" or args.joint is None):
        raise ValueError("--k-sweep re-evaluates the basic gait: use --case A and name the spring --joint")
    case = CaseOptions(
        case=args.case,
        joint=None if sweep is not None else joint,
        stiffness=args.k,
        k_max=args.k_max if args.k_max is not None else DEFAULT_K_MAX,
        knee_angle=knee,
        mode=None if sweep is not None else args.mode,
    )
    if args.quick and (args.starts is not None or args.hops is not None):
        raise ValueError("--quick is one local solve (--starts 1 --hops 0); give it without --starts or --hops")
    starts = 1 if args.quick else DEFAULT_STARTS if args.starts is None else args.starts
    hops = 0 if args.quick else DEFAULT_HOPS if args.hops is None else args.hops
    settings = OptimizerSettings(
        n_grid=args.grid,
        starts=starts,
        hops=hops,
        seed=args.seed,
        design=args.design,
        time_limit=args.time_limit,
        continuation=tuple(args.continue_from),
    )
    seeds = [GaitResult.load(path) for path in args.seed_from]
    out = check_output(args.out, OPTIMIZE)

    def progress(k: int, n: int, message: str) -> None:
        raise_if_interrupted()
        print(f"[{k}/{n}] {message}", file=sys.stderr, flush=True)

    result = optimize_gait(args.gait, args.speed, case, args.objective, settings, progress=progress, seed_results=seeds)
    result.save(out)
    if args.json:
        print(json.dumps(result.to_json_dict(), indent=2))
    else:
        print(result.summary())
        print(f"  saved to {args.out}")
    interrupted = "interrupted" in str(result.search.get("stop_reason", ""))
    if sweep is not None and result.ok:
        _write_k_sweep(args, result, sweep, settings)
    if result.status == "cut_short" or interrupted:
        print(f"hydroid: cut short: {result.message}", file=sys.stderr)
        return EXIT_INTERRUPTED if interrupted else 0
    if not result.ok:
        print(f"hydroid: {result.status}: {result.message}", file=sys.stderr)
        return EXIT_INFEASIBLE
    return 0


def _knee_angle(degrees: float | None) -> float | None:
    """``--knee-angle`` (degrees) in radians; an InputError in the user's unit when it is not in [0°, 90°)."""
    from multibody.errors import InputError

    if degrees is None:
        return None
    if not (math.isfinite(degrees) and 0.0 <= degrees < 90.0):
        raise InputError(f"--knee-angle must lie in [0, 90) degrees (a forward-bent knee), got {degrees:g}")
    return math.radians(degrees)


def _write_k_sweep(args: argparse.Namespace, result, sweep: list[float], settings) -> None:
    """``optimize --k-sweep``: the optimum re-evaluated over the stiffnesses, written to ``k_sweep.csv``."""
    from .gait.optimize import stiffness_sweep
    from .study.outputs import write_frame

    modes = (args.mode,) if args.mode is not None else (1, 2, 3, 4, 5, 6)
    table = stiffness_sweep(result, args.joint, sweep, modes, settings)
    write_frame(table, Path(args.out) / "k_sweep.csv", "csv")
    if not args.json:
        print(f"  K-sweep ({len(table)} rows, modes {', '.join(map(str, modes))}) saved to {args.out}/k_sweep.csv")


def _k_sweep(text: str) -> list[float]:
    """``KMAX:N`` → N stiffnesses evenly spaced in [0, KMAX] (N·m/rad)."""
    try:
        k_max, n = text.split(":")
        k_max_v, n_v = float(k_max), int(n)
    except ValueError:
        raise ValueError(f"--k-sweep must be KMAX:N, e.g. 600:13; got {text!r}") from None
    if not (math.isfinite(k_max_v) and k_max_v > 0 and n_v >= 2):
        raise ValueError(f"--k-sweep needs KMAX > 0 and N ≥ 2; got {text!r}")
    return [k_max_v * i / (n_v - 1) for i in range(n_v)]


def _main_job_arguments() -> argparse.Namespace:
    """``hydroid`` alone: ``study run`` of the main study into results/main on every core, parsed like a typed
    command so that every option of ``study run`` has its default."""
    argv = ["study", "run", str(MAIN_STUDY), "--out", str(MAIN_OUT), "--workers", str(os.cpu_count() or 1)]
    return _build_parser().parse_args(argv)


def _study(args: argparse.Namespace) -> int:
    from .study.lock import store_lock
    from .study.manifest import refuse_another_run
    from .study.spec import load_study

    if args.study_command == "report":
        return _study_report(args)
    spec = load_study(args.file)
    if args.reduced:
        spec = spec.reduced()
    if args.seed is not None:
        spec = dataclasses.replace(spec, seed=args.seed)
    if args.workers < 1:
        raise ValueError(f"--workers must be ≥ 1, got {args.workers}")
    out = check_output(args.out if args.out is not None else Path("results") / spec.name, STUDY)
    with store_lock(out):  # one run per store: a second refuses at once, naming this one
        refuse_another_run(out, spec)
        return _study_run(args, spec, out)


def _study_run(args: argparse.Namespace, spec, out: Path) -> int:
    """``hydroid study run``: the units, then the manifest and the report (under the store's lock)."""
    from ._git import git_commit
    from .study.report import write_manifest, write_report
    from .study.runner import run_study

    summary = run_study(spec, out, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet)
    run = {
        "workers": args.workers if args.scheduler is None else None,
        "scheduler": args.scheduler,
        "wall_time_s": summary.wall_time_s,
        "computed": summary.computed,
        "reused": summary.reused,
        "cores": os.cpu_count(),
        "git_commit": git_commit(),
    }
    write_manifest(spec, out, summary.records, run, summary.closure)
    path = write_report(spec, summary.records, out)
    print(
        f"study {spec.name}: {summary.planned} units ({summary.computed} computed, {summary.reused} from the store, "
        f"{summary.failed} failed: not optimal, or a walk that did not complete) in {summary.wall_time_s:.1f} s"
    )
    print(f"report: {path}")
    return 0


def _study_report(args: argparse.Namespace) -> int:
    """``hydroid study report DIR [--publish DEST]``: both folders checked before the report is rebuilt; a damaged
    unit is reported as such (and named here), never an abort."""
    from multibody.errors import InputError

    from .study.lock import store_lock
    from .study.manifest import read_manifest
    from .study.outputs import MANIFEST
    from .study.publish import publish, refuse_own_store
    from .study.replicate import link_replicate
    from .study.report import write_report
    from .study.store import UnitStatus

    unfinished = Path(args.dir)
    if (unfinished / "units").is_dir() and not (unfinished / MANIFEST).exists():
        raise InputError(
            f"study report {unfinished}: no {MANIFEST}: the study run that fills this store has not finished (it "
            "writes its manifest and report after its last unit; it was interrupted or is still running). Run the "
            f"same `hydroid study run FILE --out {unfinished}` again: it keeps every finished unit, then reports"
        )
    out = check_output(args.dir, REPORT)
    if args.publish is not None:
        refuse_own_store(out, args.publish)
        check_output(args.publish, PUBLISH)
    with store_lock(out, "study report"):
        spec, records = read_manifest(out)
        if args.replicate is not None:
            link_replicate(out, Path(args.replicate), spec)
        for record in records:
            if record.status == UnitStatus.DAMAGED:
                print(f"hydroid: warning: damaged unit, reported as damaged: {record.reason}", file=sys.stderr)
        path = write_report(spec, records, out)
        print(f"report: {path}")
        if args.publish is not None:
            print(f"published: {publish(out, args.publish)}")
    return 0


def _fmus_build() -> int:
    fmus_dir = Path(__file__).resolve().parents[1] / "fmus"
    if not (fmus_dir / "Makefile").is_file():
        print(f"hydroid: error: no FMU sources at {fmus_dir} (the build needs the source checkout)", file=sys.stderr)
        return EXIT_USAGE
    done = subprocess.run(["make", "--no-print-directory", "-C", str(fmus_dir), f"PYTHON={sys.executable}"])
    return done.returncode


def main(argv: list[str] | None = None) -> int:
    """Entry point; the main job on the embedded defaults is ``hydroid`` with no arguments."""
    args = _build_parser().parse_args(argv)
    with _watching_interrupts() as interrupted:
        try:
            if args.command is None:
                return _study(_main_job_arguments())
            if args.command == "summary":
                print(model_summary())
                return 0
            if args.command == "optimize":
                return _optimize(args)
            if args.command == "study":
                return _study(args)
            if args.command == "fmus":
                return args.handler(args) if hasattr(args, "handler") else _fmus_build()
            if args.command == "cosim":
                from .cosim_command import run as run_cosim_command

                return run_cosim_command(args)
        except KeyboardInterrupt:
            return _interrupted()
        except Exception as exc:
            if interrupted:  # raised because of the Ctrl-C (Exudyn turns it into a SystemError): an interrupt
                return _interrupted()
            if isinstance(exc, ValueError):  # every HydroidError is one; each kind has its exit status
                print(f"hydroid: error: {exc}", file=sys.stderr)
                return _exit_status(exc)
            if isinstance(exc, OSError):
                print(f"hydroid: error: {_os_error(exc)}", file=sys.stderr)
                return EXIT_OS
            raise
    return 0


def _interrupted() -> int:
    print("hydroid: interrupted (what was finished is kept)", file=sys.stderr)
    return EXIT_INTERRUPTED


def _os_error(exc: OSError) -> str:
    """One line for an OSError: the path(s) and the system's reason (``/x/y: No space left on device``)."""
    paths = [str(p) for p in (exc.filename, exc.filename2) if p is not None]
    reason = exc.strerror or str(exc)
    return f"{' -> '.join(paths)}: {reason}" if paths else reason


@contextmanager
def _watching_interrupts() -> Iterator[list[int]]:
    """While the command runs, Ctrl-C raises KeyboardInterrupt as usual and is also recorded in the yielded list, so
    that an exception a library makes of it (Exudyn's SystemError) is still known as an interrupt. Left alone where
    SIGINT is ignored (a background job) or outside the main thread."""
    from . import interrupts

    interrupts.reset()
    seen = interrupts.RECEIVED

    def handler(signum: int, frame) -> None:
        interrupts.record(signum)
        signal.default_int_handler(signum, frame)

    previous_unraisable = sys.unraisablehook

    def unraisable(info: sys.UnraisableHookArgs) -> None:
        """An interrupt raised inside a garbage-collection callback is dropped by Python with a traceback on stderr;
        it is recorded and raised again at the next progress point, so the traceback is left out."""
        if info.exc_type is not None and issubclass(info.exc_type, KeyboardInterrupt) and seen:
            return
        previous_unraisable(info)

    try:
        previous = signal.getsignal(signal.SIGINT)
        if previous is signal.SIG_IGN:
            yield seen
            return
        signal.signal(signal.SIGINT, handler)
    except ValueError:  # not the main thread
        yield seen
        return
    sys.unraisablehook = unraisable
    try:
        yield seen
    finally:
        signal.signal(signal.SIGINT, previous)
        sys.unraisablehook = previous_unraisable


def _exit_status(exc: ValueError) -> int:
    """The exit status of an error: bad input (2), an actuator FMU (3), a store (4) (README, "Exit codes")."""
    from multibody.errors import FMUError, StoreError

    if isinstance(exc, FMUError):
        return EXIT_FMU
    if isinstance(exc, StoreError):
        return EXIT_STORE
    return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
