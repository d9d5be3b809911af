"""Argument types shared by the commands: numbers checked when the command line is parsed, so a bad
value is a usage message (exit 2) naming the flag, never a failure deep in the work."""

from __future__ import annotations

import argparse

__all__ = ["count", "device", "seed"]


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


def device(text: str) -> str:
    """A torch device name: ``cpu``, ``cuda`` or ``cuda:N``."""
    kind, _, index = text.partition(":")
    if kind == "cpu" and not index:
        return text
    if kind != "cuda" or (index and not index.isdigit()):
        raise argparse.ArgumentTypeError(f"must be cpu, cuda or cuda:N; got {text!r}")
    return text  # whether the machine has it is checked by the command (a message, exit 1)
