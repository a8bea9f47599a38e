"""The ``replay`` CLI's flags, one per optimiser parameter of ``parameters.TABLE``, and the parameter sets and
``RetargetConfig`` they give (also what ``replay-batch --grid`` values are parsed with)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from hand_retarget_ros.method.parameters import SAME, TABLE, Param, retarget_config, value_error
from hand_retarget_ros.method.retarget import RetargetConfig


def _flag_type(prm: Param) -> Callable[[str], Any]:
    def parse(text: str) -> Any:
        try:
            return parse_value(prm, text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e).removeprefix(f"{prm.name} ")) from None

    return parse


def parse_value(prm: Param, text: str) -> Any:
    """``text`` as a value of ``prm`` (its type, range, choices; ``true``/``false`` for a bool), as its flag parses
    it; raises ``ValueError`` naming the parameter."""
    if isinstance(prm.default, bool):
        low = text.strip().lower()
        if low not in ("true", "false", "1", "0", "yes", "no", "on", "off"):
            raise ValueError(f"{prm.name} must be true or false, got {text!r}")
        return low in ("true", "1", "yes", "on")
    if prm.choices:
        if text not in prm.choices:
            raise ValueError(f"{prm.name} must be one of {'|'.join(prm.choices)}, got {text!r}")
        return text
    base = int if isinstance(prm.default, int) else float
    try:
        v = base(text)
    except ValueError:
        raise ValueError(f"{prm.name} must be {'an integer' if base is int else 'a number'}, got {text!r}") from None
    err = value_error(prm, v)
    if err:
        raise ValueError(err)
    return v


def optimiser_param(key: str) -> Param:
    """The table's optimiser parameter ``key`` names: its name (``w_task``), its ``RetargetConfig`` field
    (``weights.w_task``) or its replay flag without the dashes (``w-task``); raises ``ValueError`` listing the
    valid names."""
    for prm in TABLE:
        if prm.field and key in (prm.name, prm.field, prm.flag.removeprefix("--")):
            return prm
    valid = ", ".join(prm.name for prm in TABLE if prm.field)
    raise ValueError(f"unknown parameter {key!r}; valid: {valid} (or their RetargetConfig fields, e.g. pso.swarm)")


def add_replay_flags(parser: argparse.ArgumentParser) -> None:
    """One flag per table parameter the optimiser reads (``--iters`` for ``iterations``, ``--eval`` for
    ``eval_mode``, ``--gating/--no-gating`` for a bool), with the node's description, default and range."""
    for prm in TABLE:
        if not prm.flag:
            continue
        default = prm.default if prm.cli_default is SAME else prm.cli_default
        help_ = prm.description.replace("%", "%%") + ("" if default is None else " (default %(default)s)")
        dest = prm.name
        if isinstance(prm.default, bool):
            parser.add_argument(prm.flag, dest=dest, action=argparse.BooleanOptionalAction, default=default, help=help_)
        elif prm.choices:
            parser.add_argument(prm.flag, dest=dest, choices=prm.choices, default=default, help=help_)
        else:
            parser.add_argument(prm.flag, dest=dest, type=_flag_type(prm), default=default, help=help_)


def replay_parameters(a: argparse.Namespace) -> dict[str, Any]:
    """The parameter set (name -> value) of :func:`add_replay_flags`' flags; ``w_pose`` None = not given."""
    return {prm.name: getattr(a, prm.name) for prm in TABLE if prm.flag}


def replay_config(a: argparse.Namespace | dict[str, Any]) -> RetargetConfig:
    """The ``RetargetConfig`` of :func:`add_replay_flags`' flags (or of a parameter set of
    :func:`replay_parameters`); replay's ω_pose defaults to 1 - ω_task."""
    p = dict(a) if isinstance(a, dict) else replay_parameters(a)
    if p.get("w_pose") is None:
        p["w_pose"] = 1.0 - p.get("w_task", RetargetConfig().weights.w_task)
    return retarget_config(p)
