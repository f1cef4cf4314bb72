"""`pcsim`: the command line. Thin: each command group lives in a module of
:mod:`orchestrator.cli` that registers its parsers and returns a result dict; this module
prints it (``--json`` or a table) and turns project errors into one clear message per problem
and a non-zero exit code."""

from __future__ import annotations

import os

# The stepper's BLAS work is level 1/2 on vectors of at most ~1e5 entries: OpenBLAS threads
# cost as much as they gain there (measured: same wall time, twice the CPU), so one thread
# unless the user says otherwise. Set before NumPy is first imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import importlib  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from importlib.metadata import PackageNotFoundError, version  # noqa: E402

from catenary_fe.errors import InputError, PcsimError  # noqa: E402

# Each module has register(subparsers) adding parsers whose default `func(args) -> dict`.
COMMAND_MODULES = [
    "orchestrator.cli.catenary",
    "orchestrator.cli.pantograph",
    "orchestrator.cli.run",
    "orchestrator.cli.coupling_study",
    "orchestrator.cli.scenario",
    "orchestrator.cli.validate",
    "orchestrator.cli.sweep",
    "orchestrator.cli.calibrate",
    "orchestrator.cli.ssp",
    "orchestrator.cli.synth",
]


def _version() -> str:
    try:
        return version("pcsim")
    except PackageNotFoundError:  # running from a source tree
        return "0+unknown"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pcsim",
        description="Open pantograph-catenary simulator: FE catenary, FMI 2.0 and 3.0 pantograph "
        "co-simulation, EN 50119 / UIC 799 statistics.",
    )
    parser.add_argument("--version", action="version", version=f"pcsim {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # a command module not written yet
                continue
            raise
        mod.register(sub)
    return parser


def to_json(result) -> str:
    """Strict JSON text of a result: NumPy values converted, NaN and infinities as null
    (``NaN`` is not JSON and other tools reject it), as in the run folder's files."""
    from orchestrator.results.store import jsonable

    return json.dumps(jsonable(result), indent=2, allow_nan=False)


def emit(result: dict, args) -> None:
    """Print a command's result: JSON for machines, the command's own table for people."""
    if getattr(args, "json", False):
        sys.stdout.write(to_json(result))
    else:
        table = getattr(args, "table", None)
        sys.stdout.write(table(result) if table else to_json(result))
    sys.stdout.write("\n")


MAX_PROBLEMS_SHOWN = 20  # a file with thousands of problems: the first ones and a count


def print_problems(problems: list[str]) -> None:
    """One ``pcsim: error:`` line per problem: the first :data:`MAX_PROBLEMS_SHOWN`, then how
    many more there are."""
    for p in problems[:MAX_PROBLEMS_SHOWN]:
        print(f"pcsim: error: {p}", file=sys.stderr)
    if len(problems) > MAX_PROBLEMS_SHOWN:
        print(f"pcsim: error: ... and {len(problems) - MAX_PROBLEMS_SHOWN} more problems "
              f"({len(problems)} in all)", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Run the command line ``argv`` (default: this process's own, ``sys.argv[1:]``) and
    return its exit code."""
    code = _main(argv)
    if argv is None:
        # the process's own command line: what it made lives until the exit, and the
        # interpreter's last garbage collection over it all (numba's and matplotlib's
        # objects too) took 0.1-0.5 s of a short run; frozen, that collection skips it.
        # Files and FMUs are closed by then (with-blocks, explicit close), not by it.
        import gc

        gc.freeze()
    return code


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from orchestrator.interrupts import exit_code_for, sigterm_as_interrupt

    try:
        with sigterm_as_interrupt():  # SIGTERM: the same clean-up as Ctrl-C
            result = args.func(args)
    except InputError as exc:
        print_problems(exc.problems)
        return exc.exit_code
    except PcsimError as exc:
        print(f"pcsim: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt as exc:
        from orchestrator.interrupts import signal_name

        print(f"pcsim: interrupted ({signal_name(exc)})", file=sys.stderr)
        return exit_code_for(exc)
    if result is not None:
        try:
            emit(result, args)
        except BrokenPipeError:  # output piped into head & co.
            sys.stderr.close()
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
