"""The command-line flags every batch job shares: where its tasks run (``--workers`` / ``--ray``) and how often a
task whose worker died is retried (``--max-retries``); ``replay-batch``, ``demos collect`` and ``policy eval``."""

from __future__ import annotations

import argparse
from collections.abc import Callable


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return v


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    v = non_negative_int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text}")
    return v


def add_where_flags(
    parser: argparse.ArgumentParser,
    workers_help: str,
    ray_help: str,
    retries_help: str = "Ray retries of a task whose worker died (default 3)",
    retries_type: Callable[[str], int] = int,
) -> None:
    """``--workers N`` or ``--ray ADDRESS`` (one of them), and ``--max-retries``, with each job's own help."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int, default=1, help=workers_help)
    where.add_argument("--ray", default=None, metavar="ADDRESS", help=ray_help)
    parser.add_argument("--max-retries", type=retries_type, default=3, help=retries_help)
