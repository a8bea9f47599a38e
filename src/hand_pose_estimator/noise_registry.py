"""The ``--noise`` names and spec strings of the skeleton noise models (docs/noise_models.md).

A spec is ``NAME`` or ``NAME:key=value,key=value`` (keys are the model's dataclass fields; a tuple field takes
``lo/hi``), or several specs joined by ``+`` (a :class:`~hand_pose_estimator.noise.Compose`, applied left to
right). ``none`` is no noise.
"""

from __future__ import annotations

import argparse
import dataclasses
import re

from hand_pose_estimator.noise import (
    Compose,
    FingerDrift,
    FrameDrops,
    HandOffset,
    HPENoise,
    Occlusion,
    ShortTips,
    SkeletonNoise,
)

#: the models by their ``--noise`` name (``none`` is no model)
NOISE_MODELS: dict[str, type[SkeletonNoise]] = {
    "hpe": HPENoise,
    "finger-drift": FingerDrift,
    "short-tips": ShortTips,
    "occlusion": Occlusion,
    "hand-offset": HandOffset,
    "frame-drops": FrameDrops,
}
NOISE_NAMES: tuple[str, ...] = ("none", *NOISE_MODELS)


def parse_value(model: str, field: dataclasses.Field, text: str):
    """``text`` as a value of the type of ``field``'s default (a ValueError names the model and key)."""
    default = field.default
    try:
        if isinstance(default, bool):
            if text.lower() not in ("0", "1", "true", "false"):
                raise ValueError(text)
            return text.lower() in ("1", "true")
        if isinstance(default, tuple):
            parts = text.split("/")
            if len(parts) != len(default):
                raise ValueError(text)
            return tuple(type(d)(float(p)) if isinstance(d, int) else float(p) for d, p in zip(default, parts))
        if isinstance(default, int):
            return int(text)
        if isinstance(default, float):
            return float(text)
        return text
    except ValueError:
        kind = "lo/hi" if isinstance(default, tuple) else type(default).__name__
        raise ValueError(f"noise model {model!r}: bad value {text!r} for {field.name} (expected {kind})") from None


def make_one(spec: str) -> SkeletonNoise | None:
    """One ``NAME[:key=value,...]`` spec."""
    name, _, params = spec.strip().partition(":")
    if name == "none":
        if params:
            raise ValueError("noise model 'none' takes no parameters")
        return None
    cls = NOISE_MODELS.get(name)
    if cls is None:
        raise ValueError(f"unknown noise model {name!r}; choose from {', '.join(NOISE_NAMES)}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for item in filter(None, params.split(",")):
        key, eq, text = item.partition("=")
        key = key.strip()
        if key not in fields or not eq:
            what = f"unknown key {key!r}" if eq else f"{item!r} is not key=value"
            raise ValueError(f"noise model {name!r}: {what}; valid keys: {', '.join(fields)}")
        kwargs[key] = parse_value(name, fields[key], text.strip())
    return cls(**kwargs)


def make_noise(spec: str) -> SkeletonNoise | None:
    """The model of a ``--noise`` spec (None for ``none``); a ValueError names the bad model, key or value."""
    parts = re.split(r"\+(?=[a-z])", spec.strip())
    models = [m for m in map(make_one, parts) if m is not None]
    if not models:
        return None
    return models[0] if len(models) == 1 else Compose(tuple(models))


def noise_arg(spec: str) -> str:
    """argparse ``type=`` of ``--noise``: the spec checked with :func:`make_noise` (a bad one is one usage error
    listing the models), returned as the string."""
    try:
        make_noise(spec)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return spec
