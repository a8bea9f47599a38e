"""Parameter sweeps: ``KEY=V1,V2,...`` specs over the retarget parameter table -> the settings they span."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

from hand_retarget_ros.method.replay_flags import optimiser_param, parse_value, replay_config
from hand_retarget_ros.method.retarget import RetargetConfig


@dataclass(frozen=True)
class GridAxis:
    """One swept parameter (its table name) and its values, in the order given."""

    name: str
    values: tuple[Any, ...]


@dataclass(frozen=True)
class Setting:
    """One point of a sweep: its name (``w_task=0.5,swarm=8``; ``""`` without a grid), the swept values and the
    ``RetargetConfig`` they give on top of the command's flags."""

    name: str
    config: RetargetConfig
    values: dict[str, Any] = field(default_factory=dict)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "values": dict(self.values)}


def parse_axis(spec: str) -> GridAxis:
    """``KEY=V1,V2,...`` -> a :class:`GridAxis`; ``KEY`` is a parameter's name, its ``RetargetConfig`` field or its
    replay flag (``swarm``, ``pso.swarm``, ``iters``); each value is checked against the table. Raises
    ``ValueError`` with the reason."""
    key, sep, rest = spec.partition("=")
    if not sep or not key.strip() or not rest.strip():
        raise ValueError(f"expected KEY=V1,V2,..., got {spec!r}")
    prm = optimiser_param(key.strip())
    texts = [t.strip() for t in rest.split(",")]
    if any(not t for t in texts):
        raise ValueError(f"{spec!r}: an empty value")
    values = tuple(parse_value(prm, t) for t in texts)
    if len(set(values)) != len(values):
        raise ValueError(f"{spec!r}: a value given twice")
    return GridAxis(prm.name, values)


def _text(v: Any) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    return f"{v:g}" if isinstance(v, float) else str(v)


def grid_settings(base: dict[str, Any], axes: list[GridAxis]) -> list[Setting]:
    """Every combination of ``axes`` (the first varies slowest) on top of the parameter set ``base`` (the replay
    flags' values, :func:`~hand_retarget_ros.method.replay_flags.replay_parameters`). ω_pose follows each setting's
    ω_task (1 - ω_task) unless it is given or swept, as ``replay`` does. Raises ``ValueError`` for an axis swept
    twice or a combination the core configs reject."""
    names = [ax.name for ax in axes]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"--grid: {', '.join(twice)} swept twice")
    out = []
    for combo in itertools.product(*(ax.values for ax in axes)):
        values = dict(zip(names, combo, strict=True))
        name = ",".join(f"{k}={_text(v)}" for k, v in values.items())
        try:
            cfg = replay_config({**base, **values})
        except ValueError as e:
            raise ValueError(f"--grid {name}: {e}") from None
        out.append(Setting(name, cfg, values))
    return out
