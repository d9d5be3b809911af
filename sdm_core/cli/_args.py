"""Argument types shared by the commands: numbers checked when the command line is parsed, so a bad
value is a usage message (exit 2) naming the flag, never a failure deep in the work."""

from __future__ import annotations

import argparse

__all__ = ["add_category", "category_of", "count", "device", "seed"]

CATEGORY_FILE = "category.json"  # a category document inside a data folder is used without a flag


def seed(text: str) -> int:
    """A seed: an integer in [0, 2**32)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer in [0, 2**32); got {text!r}") from None
    if not 0 <= value < 2 ** 32:
        raise argparse.ArgumentTypeError(f"must be an integer in [0, 2**32); got {value}")
    return value


def count(low: int, high: int):
    """An integer count in [low, high] (high keeps a typo from asking for a terabyte)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer in [{low}, {high:,}]; got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be an integer in [{low}, {high:,}]; got {value:,}")
        return value

    return parse


def add_category(parser, what: str) -> None:
    """``--category NAME`` and ``--category-file FILE`` (a user category; exclusive)."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--category", help=f"built-in category name of {what}")
    group.add_argument("--category-file", metavar="FILE",
                       help=f"your own category of {what}: an sdm-category JSON file (see sdm_core.categories)")


def category_of(args, folder=None):
    """The CategorySpec the flags name; without a flag, ``category.json`` inside `folder` (a data
    folder may carry its own category); else None."""
    from pathlib import Path

    from ..categories import get_category, load_category

    if getattr(args, "category_file", None):
        return load_category(args.category_file)
    if getattr(args, "category", None):
        return get_category(args.category)
    if folder is not None and (Path(folder) / CATEGORY_FILE).is_file():
        return load_category(Path(folder) / CATEGORY_FILE)
    return None


def device(text: str) -> str:
    """A torch device name: ``cpu``, ``cuda`` or ``cuda:N``."""
    kind, _, index = text.partition(":")
    if kind == "cpu" and not index:
        return text
    if kind != "cuda" or (index and not index.isdigit()):
        raise argparse.ArgumentTypeError(f"must be cpu, cuda or cuda:N; got {text!r}")
    return text  # whether the machine has it is checked by the command (a message, exit 1)


def add_scheduler(parser, what: str) -> None:
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help=f"{what} on an existing dask cluster (tcp://host:8786; needs sdm_core[dask]); excludes "
                        "--workers")


def dask_client(args):
    """A dask Client connected to ``--scheduler`` (None without it); the error names the address and the fix."""
    from .._extras import require
    from ..exceptions import InvalidInputError

    if not getattr(args, "scheduler", None):
        return None
    if getattr(args, "workers", None) not in (None, 1, -1):  # (-1: sdm evaluate's "one per core", the default)
        raise InvalidInputError("--scheduler and --workers exclude each other: the cluster's workers do the work")
    distributed = require("distributed")
    try:
        return distributed.Client(args.scheduler, timeout=5)
    except (OSError, TimeoutError, ValueError) as err:
        raise InvalidInputError(f"--scheduler {args.scheduler!r}: no dask scheduler answers there "
                                f"({type(err).__name__}: {err}); start one (dask scheduler) or give its "
                                "tcp://host:port") from None
