"""The `workbench` command: run | report | compare | codegen | list | model. Thin: the work is in
study/, report/ and codegen/; `catalog` (``workbench list``) is the command line's own module.

Exit status (docs/cli.md, "Exit status"): 0 done; 1 a job of `run` failed (its result is stored as
failed); 2 bad input (`SpecError`: one line naming the file, the key and what was expected) or a
tool that fails (`BuildError`: ``workbench codegen: <reason>``), before any job starts; 3 an
internal error: one line naming it and the file its traceback was written to; 130 interrupted;
141 the reader of its output went away (``| head``), quietly.

Logging: the package's modules log through `logging` (``log = logging.getLogger(__name__)``)
what they skip and why; `main` sends the ``workbench`` loggers' warnings to stderr, one line
each (``warning: ...``), and with ``-v`` / ``--verbose`` their debug messages too.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import tempfile
import time
import traceback
from pathlib import Path

from workbench.errors import SpecError, WorkbenchError

log = logging.getLogger(__name__)


class _OneLine(logging.Handler):
    """A log record as one line on the current ``sys.stderr``: ``warning: message`` (debug and
    info lines also name their module)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            text = " ".join(self.format(record).split())
            who = f"{record.name}: " if record.levelno < logging.WARNING else ""
            print(f"{record.levelname.lower()}: {who}{text}", file=sys.stderr)
        except Exception:  # noqa: BLE001 - logging's own contract: a broken handler never raises
            self.handleError(record)


def configure_logging(verbose: bool = False) -> None:
    """The ``workbench`` loggers to stderr, one line a record: warnings and errors, and the
    debug messages too when `verbose`. Called once a command; calling it again replaces the
    handler it installed (tests call `main` many times in one process)."""
    root = logging.getLogger("workbench")
    for h in [h for h in root.handlers if isinstance(h, _OneLine)]:
        root.removeHandler(h)
    root.addHandler(_OneLine())
    root.setLevel(logging.DEBUG if verbose else logging.WARNING)


def _study_path(arg: str) -> str:
    """A study TOML file, or the name of one in studies/ (`workbench.cli.catalog.study_file`:
    a SpecError listing the known ones and the closest, for a name that is neither)."""
    from workbench.cli.catalog import study_file

    return study_file(arg)


def _selection(args: argparse.Namespace):
    from workbench.study.select import Selection

    return Selection(tuple(args.design or ()), tuple(args.scenario or ()),
                     tuple(args.stage or ()))


def _cmd_run(args: argparse.Namespace) -> int:
    from workbench.study import load_study, make_executor, run_study
    from workbench.study.select import select_study
    from workbench.study.store import check_out_dir

    study = select_study(load_study(_study_path(args.study)), _selection(args))
    if args.workers is not None and args.workers < 1:
        raise SpecError("--workers", "workers", "an integer >= 1", args.workers)
    out = Path(args.out) if args.out else Path("reports") / study.name
    if args.dry_run:
        return _dry_run(study, out, args)
    check_out_dir(out)  # at once; run_study checks again under the directory's lock
    _use_cache_dir(args.cache_dir)
    for note in (*study.notes, *_backend_notes(study)):
        print(f"note: {note}", file=sys.stderr)
    executor = make_executor(args.scheduler, args.workers)
    summary = run_study(study, out, executor, retry_failed=args.retry_failed,
                        progress=not args.quiet)
    if summary.interrupted:
        print(f"interrupted: {summary.ran} new results stored in {out}; run again to resume",
              file=sys.stderr)
        return 130
    print(f"ran {summary.ran} ({summary.ok} ok, {summary.failed} failed), "
          f"{summary.skipped} already stored", file=sys.stderr)
    if not args.no_report:
        _write_report(out)
    return _failure_status(summary)


def _write_report(out, select=None) -> None:
    """Write the report of a study directory and print its paths; a directory that takes no
    more writes (full, read-only, a file size limit) is one line (exit 2): its store is kept."""
    from workbench.report import write_report
    from workbench.study.runner import NO_WRITE_ERRNOS

    try:
        paths = write_report(out, select or None)
    except OSError as err:
        if err.errno not in NO_WRITE_ERRNOS:
            raise
        raise SpecError(str(out), "--out", "a writable output directory with free space "
                        f"(writing the report failed: {err}); the results stay in its store: "
                        f"free space and run `workbench report {out}`") from None
    for path in paths:
        print(path)


def _failure_status(summary) -> int:
    """Exit status of a finished run: 0 if every job gave a result (a fallen or diverged
    walk is one), else 1 after a last line counting the failed jobs with the first reasons."""
    if not summary.failures:
        return 0
    first = "; ".join(f"{name}: {' '.join(str(why).split())}"  # whole: the "(at file:line)"
                      for name, why in summary.failures[:3])
    more = f"; ... ({len(summary.failures) - 3} more)" if len(summary.failures) > 3 else ""
    print(f"{len(summary.failures)} of {summary.total} jobs failed: {first}{more}",
          file=sys.stderr)
    return 1


def _use_cache_dir(path: str | None) -> None:
    """``--cache-dir``: the build cache of the compiled MPC for this run and its workers."""
    if path:
        from workbench.codegen.cache import ENV

        os.environ[ENV] = str(Path(path).expanduser().resolve())


def _backend_notes(study) -> list[str]:
    """One line when designs asking for the compiled MPC will run the Python one here."""
    from workbench.codegen.checks import BuildError, compiler
    from workbench.study.runner import MPC_STAGES

    wanted = [d for d in study.designs if d.params.get("mpc.backend") != "python"]
    if not wanted or not any(s.name in MPC_STAGES for s in study.stages):
        return []
    try:
        compiler()
    except BuildError as e:
        return [f"{e}: the {len(wanted)} designs with mpc.backend = auto or c run the Python "
                "MPC (the mpc_backend column says so)"]
    return []


def _dry_run(study, out: Path, args: argparse.Namespace) -> int:
    """``run --dry-run``: print how the study expands and an estimate of its wall time;
    nothing runs, nothing is written."""
    from workbench.report.plan import dry_run_text, estimate_text

    print(dry_run_text(study, str(out)))
    print()
    print(estimate_text(study, out, args.workers or os.cpu_count() or 1, args.retry_failed))
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    """``list TOPIC``: the keys, schedules, plugins, studies or robot models."""
    from workbench.cli.catalog import listing

    if args.model and args.topic != "keys":
        raise SpecError("<command line>", "--model", "the topic keys (list keys --model: the "
                        "keys of a robot model file)", args.topic)
    print(listing(args.topic, args.dir, model=args.model))
    return 0


def _add_list(sub) -> None:
    from workbench.cli.catalog import TOPICS

    lst = sub.add_parser("list", help="what the tool knows: " + ", ".join(TOPICS))
    lst.add_argument("topic", choices=TOPICS, help="keys (design, dart.*, codegen.*: type, "
                     "default, unit, meaning), schedules (named tables), plugins (QP solvers), "
                     "studies (study files of --dir), models (robot models)")
    lst.add_argument("--dir", default="studies", help="where `list studies` looks "
                     "(default studies/)")
    lst.add_argument("--model", action="store_true", help="with keys: the keys of a robot "
                     "model file (models/README.md) instead of a design's")
    lst.set_defaults(func=_cmd_list)


class _Version(argparse.Action):
    """``--version``: the package version and git commit, computed only when asked."""

    def __init__(self, option_strings, dest, **kw):
        super().__init__(option_strings, dest, nargs=0, help="print the version and exit")

    def __call__(self, parser, namespace, values, option_string=None):
        from workbench.machine import project_version

        print(f"workbench {project_version()}")
        parser.exit()


def _cmd_report(args: argparse.Namespace) -> int:
    _write_report(args.dir, _selection(args))
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from workbench.report.compare import compare_text
    from workbench.study.compare import run_schedules

    metrics = run_schedules(args.tables, args.workers) if args.run else None
    print(compare_text(args.tables, metrics))
    return 0


def _cmd_codegen(args: argparse.Namespace) -> int:
    from workbench import codegen
    from workbench.codegen.prefix import check_prefix
    from workbench.study import resolve_design

    if args.solver:
        codegen.check_solver(args.solver, "<command line>", "--solver")
    check_prefix(args.prefix)
    design = resolve_design(_study_path(args.study), args.design)
    solver = args.solver or codegen.default_solver(design)
    try:
        pkg = codegen.generate_package(design, args.out, solver, force=args.force,
                                       prefix=args.prefix)
    except codegen.BuildError as err:
        print(f"workbench codegen: {err}", file=sys.stderr)
        return 2
    counts = ", ".join(f"{k} {v}" for k, v in pkg.status_counts.items())
    print(f"wrote {pkg.path} (design {design.name}, {pkg.solver}): {pkg.n_vectors} vectors "
          f"({counts}; {pkg.n_active} with active ZMP rows); make test: {pkg.test_passed} passed, "
          f"{pkg.test_failed} failed")
    if pkg.kept:
        print(f"kept {len(pkg.kept)} of yours in {pkg.path}: {', '.join(pkg.kept)}",
              file=sys.stderr)
    if pkg.dropped:
        print(f"note: {len(pkg.dropped)} inputs left out of the vectors, no reliable "
              f"{pkg.solver} reference (their tags: cpmpc_package.json)", file=sys.stderr)
    return 0


def _add_filters(p: argparse.ArgumentParser, verb: str) -> None:
    """``--design``, ``--scenario``, ``--stage``: globs (repeatable) selecting the jobs."""
    for what in ("design", "scenario", "stage"):
        p.add_argument(f"--{what}", action="append", metavar="GLOB",
                       help=f"{verb} only the jobs of the {what}s matching this name or "
                       "shell glob (C*, push_?); repeat for more")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="workbench", description="Design workbench for Capture-Point MPC walking controllers")
    parser.add_argument("--version", action=_Version)
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="also print the debug messages (what was skipped and why)")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run a study (resumes; only what is missing runs)")
    run.add_argument("study", help="study TOML file, or the name of one in studies/ (as "
                     "`workbench list studies` prints it)")
    run.add_argument("--out", help="output directory (default reports/<study name>/)")
    run.add_argument("--workers", type=int, help="local worker processes (default: all cores)")
    run.add_argument("--scheduler", help="Dask scheduler address tcp://HOST:PORT")
    run.add_argument("--retry-failed", action="store_true", help="run failed designs again")
    run.add_argument("--no-report", action="store_true", help="do not write the report")
    run.add_argument("--quiet", "--no-progress", dest="quiet", action="store_true",
                     help="no progress bar (a live bar on a terminal, plain lines otherwise)")
    run.add_argument("--cache-dir", help="build cache of the compiled MPC (default "
                     "$CPMPC_CACHE_DIR, else ~/.cache/cpmpc-workbench)")
    run.add_argument("--dry-run", action="store_true", help="print the expanded designs x "
                     "stages x scenarios and the job count; run nothing")
    _add_filters(run, "run")
    run.set_defaults(func=_cmd_run)

    rep = sub.add_parser("report", help="write report.md, report.html, results.csv of a study")
    rep.add_argument("dir", help="study output directory (holding results.sqlite)")
    _add_filters(rep, "report")
    rep.set_defaults(func=_cmd_report)

    cmp_ = sub.add_parser("compare", help="schedule tables side by side")
    cmp_.add_argument("tables", nargs="+", help="named tables or schedule TOML files")
    cmp_.add_argument("--run", action="store_true", help="also run the nominal walk of each")
    cmp_.add_argument("--workers", type=int, help="local worker processes for --run")
    cmp_.set_defaults(func=_cmd_compare)

    gen = sub.add_parser("codegen", help="C package of a study design's MPC step (built, tested)")
    gen.add_argument("study", help="study TOML file, or the name of one in studies/")
    gen.add_argument("--design", required=True, help="name of one of the study's designs")
    gen.add_argument("--out", required=True, help="output directory of the C package")
    gen.add_argument("--solver", help="code-generating QP plugin (default: the design's "
                                      "codegen.solver, else its mpc.solver if it generates C, "
                                      "else daqp)")
    gen.add_argument("--force", action="store_true", help="replace a previous package at "
                     "--out: only the files this tool wrote there (its manifest), keeping what "
                     "you added; a directory this tool did not create is never written into")
    gen.add_argument("--prefix", default="cpmpc", help="the C names' prefix (default cpmpc: "
                     "cpmpc_step, CPMPC_M); another one, e.g. walker_c, lets two packages link "
                     "into one program (walker_c_step, WALKER_C_M)")
    gen.set_defaults(func=_cmd_codegen)
    _add_list(sub)
    from workbench.report.model_cli import add_model_parser

    add_model_parser(sub)
    for p in sub.choices.values():  # `workbench run -v ...` as well as `workbench -v run ...`
        p.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                       help="also print the debug messages (what was skipped and why)")
    return parser


def _internal_error(err: BaseException) -> int:
    """One line naming an unexpected error and the file its traceback was written to: 3."""
    name = f"workbench-traceback-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.txt"
    path = Path(tempfile.gettempdir()) / name
    try:
        path.write_text("".join(traceback.format_exception(type(err), err, err.__traceback__)))
        where = f"traceback in {path}"
    except OSError as werr:
        where = f"its traceback could not be written ({werr.strerror})"
    what = " ".join(str(err).split()) or "(no message)"
    print(f"internal error: {type(err).__name__}: {what} ({where}; please report it)",
          file=sys.stderr)
    return 3


def _closed_pipe() -> int:
    """The reader of stdout went away (``| head -1``): no more output, no traceback."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # the interpreter's last flush goes nowhere
    except (OSError, ValueError) as err:  # stdout is not a file descriptor (captured)
        log.debug("stdout not redirected to %s after the closed pipe: %s", os.devnull, err)
    return 141


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `workbench` console script; returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = build_parser().parse_args(argv)
        configure_logging(args.verbose)
        status = args.func(args)
        sys.stdout.flush()
        return status
    except SpecError as err:
        print("error: " + " ".join(str(err).split()), file=sys.stderr)
        return 2
    except BrokenPipeError:
        return _closed_pipe()
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except WorkbenchError as err:
        if err.exit_status == 3:
            return _internal_error(err)
        command = next((a for a in argv if not a.startswith("-")), "")
        print(f"workbench {command}: " + " ".join(str(err).split()), file=sys.stderr)
        return err.exit_status
    except Exception as err:  # noqa: BLE001 - the one place an unexpected error is reported
        return _internal_error(err)
