"""What the benchmarks share: the scene they run in, the cached synthetic operator bags, seeds, table printing.

A benchmark imports it as ``import bench_common`` (a script's own folder is on ``sys.path``); the package
itself comes from the install (``pip install -e .`` / the Makefile's venv).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np

from hand_pose_estimator.noise_registry import make_noise
from hand_pose_estimator.operator.synth_bag import SynthResult, synthesize, synthesize_depth_hpe, write_synth_bag
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig
from hand_retarget_ros.config import DEFAULT_HAND, load_scene

#: the hand every benchmark's synthetic operator and replay use (the CLI's default)
HAND = DEFAULT_HAND


def synth_operator(
    seed: int, rate_hz: float = 60.0, *, depth_hpe: bool = False, noise: str = "hpe", plan_on: str = "robot"
) -> SynthResult:
    """A seeded synthetic operator in the default scene: the ground truth with the ``noise`` model (a
    ``--noise`` spec, docs/noise_models.md; default ``hpe``), or with ``depth_hpe`` every frame rendered by the
    synthetic depth camera and estimated by the shipped network. ``plan_on``: ``OperatorConfig.plan_on``."""
    setup = load_scene()
    scene, camera = setup.scene, setup.camera
    op = OperatorConfig(seed=seed, rate_hz=rate_hz, plan_on=plan_on)
    if depth_hpe:
        return synthesize_depth_hpe(HAND, scene, op, camera)
    return synthesize(HAND, scene, op, make_noise(noise), camera)


def bag_path(out: Path, kind: str, seed: int, plan_on: str = "robot") -> Path:
    """Where the benches cache operator ``seed``'s bag of input ``kind`` (a noise spec) under ``out``; the
    robot-planned bags keep their earlier names, the others get their ``plan_on`` as a prefix."""
    prefix = "" if plan_on == "robot" else f"{plan_on}_"
    return out / "bags" / f"{prefix}{re.sub(r'[^A-Za-z0-9.-]+', '_', kind)}_seed{seed}.mcap"


def make_bag(
    path: Path,
    seed: int,
    rate_hz: float = 60.0,
    *,
    depth_hpe: bool = False,
    noise: str = "hpe",
    plan_on: str = "robot",
    overwrite: bool = False,
    on_write: Callable[[SynthResult], None] | None = None,
) -> Path:
    """The skeleton bag of :func:`synth_operator` at ``path``, cached: written only when missing (or with
    ``overwrite``); ``on_write`` sees the freshly synthesised operator."""
    if path.exists() and not overwrite:
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    setup = load_scene()
    res = synth_operator(seed, rate_hz, depth_hpe=depth_hpe, noise=noise, plan_on=plan_on)
    write_synth_bag(path, res, setup.camera, setup.camera_frame_id, overwrite=overwrite)
    if on_write is not None:
        on_write(res)
    return path


def fmt(x: float | None, spec: str = ".1f") -> str:
    """A table cell: ``x`` formatted, or "-" for no value."""
    return "-" if x is None else format(x, spec)


def mean_sem(xs: Iterable[float]) -> str:
    """ "mean ± standard error of the mean" (3 decimals), "-" for no values."""
    a = np.asarray(list(xs), float)
    return f"{a.mean():.3f} ± {a.std() / np.sqrt(len(a)):.3f}" if len(a) else "-"


def table_header(columns: Sequence[str]) -> str:
    """A markdown table's header and separator lines."""
    return "| " + " | ".join(columns) + " |\n" + "|---" * len(columns) + "|"
