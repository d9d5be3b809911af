"""`sdm`: the command-line entry point (argparse). Each subcommand lives in its own module."""

from __future__ import annotations

import argparse
import logging
import sys

from ..exceptions import SdmError
from . import (
    analyze,
    bench,
    convert,
    demo,
    edit,
    evaluate,
    fit,
    generate,
    import_,
    interpolate,
    prepare,
    refine,
    register,
    train,
    validate,
)

__all__ = ["main", "build_parser", "describe_os_error"]

_COMMANDS = (validate, convert, import_, analyze, register, prepare, train, fit, generate, interpolate, refine, edit, evaluate, bench, demo)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sdm", description="SDM-NET structure analysis, refinement and "
                                     "generation (sdm_core).")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in _COMMANDS:
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run `sdm`; returns the exit code (0 ok, 1 bad input, 2 usage)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.run(args) or 0)
    except SdmError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except OSError as err:  # the file system refused a path the user named (missing, a folder, full disk)
        print(f"error: {describe_os_error(err)}", file=sys.stderr)
        return 1


def describe_os_error(err: OSError) -> str:
    """One line for an OSError: the path(s), the system's reason, and what to check.

    >>> describe_os_error(IsADirectoryError(21, "Is a directory", "out"))
    "'out': Is a directory (check the path, its permissions and the free disk space)"
    """
    where = ", ".join(repr(str(f)) for f in (err.filename, err.filename2) if f is not None)
    reason = err.strerror or str(err) or type(err).__name__
    return f"{where + ': ' if where else ''}{reason} (check the path, its permissions and the free disk space)"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
