"""The configuration layer: strict YAML loading (ConfigError naming file + key path), configs that validate
themselves, each default written once, and one-line exit code 2 for config mistakes in nodes and the CLI."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from rclpy.node import Node

from hand_retarget_ros.cli import build_parser
from hand_retarget_ros.config import (
    DEFAULT_CAMERA_FRAME,
    DEFAULT_HAND,
    DEFAULT_SCENE,
    ConfigError,
    SceneSetup,
    find_config,
    load_scene,
)
from hand_retarget_ros.method.ik import IKConfig
from hand_retarget_ros.method.pso import PSOConfig
from hand_retarget_ros.method.retarget import RetargetConfig
from hand_retarget_ros.model.energies import EnergyWeights
from hand_retarget_ros.model.hand_model import HandMapping
from hand_retarget_ros.model.intrinsics import Intrinsics
from hand_retarget_ros.model.scene import ObjectConfig, SceneConfig
from hand_retarget_ros.model.skeleton import CameraExtrinsics
from hand_retarget_ros.ros.nodes import run_node
from hand_retarget_ros.ros.nodes.retarget_node import PARAMETERS, check_parameters
from ros_helpers import CONFIG, ros_env, run_node_process, write_params

SCENE = yaml.safe_load((CONFIG / "scene.yaml").read_text())


def scene_file(tmp_path: Path, **object_changes) -> Path:
    d = yaml.safe_load((CONFIG / "scene.yaml").read_text())
    d["scene"]["object"].update(object_changes)
    p = tmp_path / "bad_scene.yaml"
    p.write_text(yaml.safe_dump(d))
    return p


def config_error(fn, *args) -> ConfigError:
    with pytest.raises(ConfigError) as e:
        fn(*args)
    assert "\n" not in str(e.value)
    return e.value


# --- strict loading ----------------------------------------------------------------------------------
def test_shipped_scene_loads() -> None:
    s = load_scene()
    assert isinstance(s, SceneSetup) and s.path == find_config(DEFAULT_SCENE)
    assert s.camera_frame_id == DEFAULT_CAMERA_FRAME and s.scene.object.shape == SCENE["scene"]["object"]["shape"]
    np.testing.assert_allclose(s.camera.position, SCENE["camera"]["position"])
    z = s.camera.rotation[:, 2]  # the optical axis looks at look_at
    target = np.asarray(SCENE["camera"]["look_at"]) - s.camera.position
    np.testing.assert_allclose(z, target / np.linalg.norm(target), atol=1e-9)


def test_unknown_key_lists_the_valid_keys(tmp_path: Path) -> None:
    p = scene_file(tmp_path, colour="red")
    e = config_error(load_scene, p)
    assert str(p) in str(e) and e.key == "scene.object.colour" and e.path == p
    assert "valid keys" in str(e) and all(k in str(e) for k in ("shape", "size", "mass", "friction"))
    top = tmp_path / "top.yaml"
    top.write_text("scene: {}\ncamera: {}\nlights: 3\n")
    assert config_error(load_scene, top).key == "lights"


def test_missing_required_key(tmp_path: Path) -> None:
    d = yaml.safe_load(find_config(DEFAULT_HAND).read_text())
    del d["tip_points"]
    p = tmp_path / "hand.yaml"
    p.write_text(yaml.safe_dump(d))
    e = config_error(HandMapping.from_yaml, p)
    assert str(p) in str(e) and e.key == "tip_points" and "missing required key" in str(e)


def test_wrong_type_names_the_key_and_what_was_expected(tmp_path: Path) -> None:
    p = scene_file(tmp_path, size="big")
    e = config_error(load_scene, p)
    assert str(p) in str(e) and e.key == "scene.object.size" and "expected a list of numbers" in str(e)
    p = scene_file(tmp_path, size=[0.03, "x"])
    assert config_error(load_scene, p).key == "scene.object.size[1]"
    d = yaml.safe_load(find_config(DEFAULT_HAND).read_text())
    d["add_base"] = "yes please"
    h = tmp_path / "hand.yaml"
    h.write_text(yaml.safe_dump(d))
    e = config_error(HandMapping.from_yaml, h)
    assert e.key == "add_base" and "true or false" in str(e)


def test_bad_value_from_post_init_names_file_and_key(tmp_path: Path) -> None:
    p = scene_file(tmp_path, mass=-1.0)
    e = config_error(load_scene, p)
    assert str(p) in str(e) and e.key == "scene.object.mass" and "-1.0" in str(e)
    p.write_text("scene:\n  timestep: 0\ncamera:\n  position: [0, 1, 1]\n  look_at: [0, 1, 1]\n")
    e = config_error(load_scene, p)
    assert e.key == "scene.timestep"
    p.write_text("camera:\n  position: [0, .nan, 1]\n  quat_wxyz: [1, 0, 0, 0]\n")
    assert config_error(load_scene, p).key == "camera.position"
    p.write_text("scene: [1, 2]\n")
    assert config_error(load_scene, p).key == "scene"
    p.write_text("scene: {object: {shape: sphere\n")
    e = config_error(load_scene, p)
    assert e.path == p and "not valid YAML" in str(e)


def test_intrinsics_yaml_is_strict(tmp_path: Path) -> None:
    good = yaml.safe_load(find_config("camera_intrinsics.yaml").read_text())
    p = tmp_path / "cam.yaml"
    p.write_text(yaml.safe_dump({**good, "image_width": "wide"}))
    e = config_error(Intrinsics.from_yaml, p)
    assert str(p) in str(e) and e.key == "image_width" and "an integer" in str(e)
    p.write_text(yaml.safe_dump({**good, "lens": "fisheye"}))
    e = config_error(Intrinsics.from_yaml, p)
    assert e.key == "lens" and "camera_matrix" in str(e)
    p.write_text(yaml.safe_dump({"intrinsics": {"width": 320, "height": 240, "fx": 1.0, "fy": -2.0, "cx": 1, "cy": 1}}))
    e = config_error(Intrinsics.from_yaml, p)
    assert e.key == "intrinsics.fy" and "fy must be > 0, got -2.0" in str(e)
    p.write_text(yaml.safe_dump({"width": 320, "fx": 1.0, "fy": 2.0, "cx": 1, "cy": 1}))
    assert config_error(Intrinsics.from_yaml, p).key == "height"


# --- configs validate themselves ---------------------------------------------------------------------
@pytest.mark.parametrize(
    "make, field, value",
    [
        (lambda: EnergyWeights(w_task=-0.5), "w_task", "-0.5"),
        (lambda: EnergyWeights(w_pose=float("nan")), "w_pose", "nan"),
        (lambda: EnergyWeights(w_task=0.0, w_pose=0.0), "w_task + w_pose", "0.0"),
        (lambda: EnergyWeights(d_max=0.0), "d_max", "0.0"),
        (lambda: PSOConfig(swarm=0), "swarm", "0"),
        (lambda: PSOConfig(phi_g=-1.0), "phi_g", "-1.0"),
        (lambda: PSOConfig(patience=0), "patience", "0"),
        (lambda: IKConfig(damping=-1e-3), "damping", "-0.001"),
        (lambda: RetargetConfig(eval_mode="magic"), "eval_mode", "'magic'"),
        (lambda: RetargetConfig(threads=-1), "threads", "-1"),
        (lambda: RetargetConfig(grip_offset=float("inf")), "grip_offset", "inf"),
        (lambda: ObjectConfig(shape="box", size=[0.03, 0.03]), "size", "[0.03, 0.03]"),
        (lambda: SceneConfig(table_half_size=[0.4, 0.4]), "table_half_size", "[0.4, 0.4]"),
        (lambda: CameraExtrinsics(np.zeros(3), np.zeros(4)), "quat_wxyz", "[0.0, 0.0, 0.0, 0.0]"),
    ],
)
def test_configs_reject_bad_values_naming_field_and_value(make, field, value) -> None:
    with pytest.raises(ValueError) as e:
        make()
    assert str(e.value).startswith(field) and value in str(e.value), str(e.value)


def test_defaults_are_valid() -> None:
    for cls in (EnergyWeights, PSOConfig, IKConfig, RetargetConfig, ObjectConfig, SceneConfig, CameraExtrinsics):
        cls()


def test_node_check_parameters_uses_the_core_configs() -> None:
    node_yaml = yaml.safe_load((CONFIG / "retarget_node.yaml").read_text())["retarget_node"]["ros__parameters"]
    s = load_scene()
    p = {
        **node_yaml,
        "camera_frame_id": s.camera_frame_id,
        "camera_position": s.camera.position.tolist(),
        "camera_quat_wxyz": s.camera.quat_wxyz.tolist(),
    }
    assert set(PARAMETERS) <= set(p) and check_parameters(p) is None
    assert check_parameters({**p, "w_task": -0.5}).startswith("w_task must be a finite weight >= 0, got -0.5")
    assert check_parameters({**p, "w_task": 0.0, "w_pose": 0.0}).startswith("w_task + w_pose must be > 0")
    assert check_parameters({**p, "horizon": 0.0}) == "horizon must be > 0, got 0.0"
    assert check_parameters({**p, "grip_offset": float("nan")}).startswith("grip_offset must be finite")
    assert check_parameters({**p, "camera_quat_wxyz": [0.0] * 4}).startswith("camera_quat_wxyz must be")
    assert check_parameters({**p, "empty_behavior": "panic"}).startswith("empty_behavior must be one of")


# --- each default written once -----------------------------------------------------------------------
def test_params_yamls_repeat_the_core_defaults_exactly() -> None:
    """config/*_node.yaml spell the defaults out for the reader; they must equal the dataclasses'."""
    node = yaml.safe_load((CONFIG / "retarget_node.yaml").read_text())["retarget_node"]["ros__parameters"]
    d = RetargetConfig()
    core = {
        "method": d.method,
        "eval_mode": d.eval_mode,
        "swarm": d.pso.swarm,
        "iterations": d.pso.iterations,
        "w_task": d.weights.w_task,
        "w_pose": d.weights.w_pose,
        "horizon": d.horizon,
        "threads": d.threads,
        "gating": d.pso.gating,
        "w_smooth": d.weights.w_smooth,
        "seed": d.pso.seed,
    }
    assert {k: node[k] for k in core} == core
    assert node["grip_offset"] < 0 and RetargetConfig(grip_offset=None).grip_offset == EnergyWeights().grip_offset
    for name in ("retarget_node", "sim_node", "camera_node"):
        p = yaml.safe_load((CONFIG / f"{name}.yaml").read_text())[name]["ros__parameters"]
        assert (p["hand_yaml"], p["scene_yaml"]) == (DEFAULT_HAND, DEFAULT_SCENE), name
    cam = yaml.safe_load((CONFIG / "camera_node.yaml").read_text())["camera_node"]["ros__parameters"]
    assert cam["frame_id"] == DEFAULT_CAMERA_FRAME == SCENE["camera"]["frame_id"]


def test_cli_defaults_come_from_the_dataclasses() -> None:
    a = build_parser().parse_args(["replay", "in.mcap"])
    d = RetargetConfig()
    assert (a.method, a.eval, a.swarm, a.iters, a.w_task, a.w_smooth, a.horizon, a.threads, a.seed) == (
        d.method,
        d.eval_mode,
        d.pso.swarm,
        d.pso.iterations,
        d.weights.w_task,
        d.weights.w_smooth,
        d.horizon,
        d.threads,
        d.pso.seed,
    )
    assert (a.hand, a.scene) == (DEFAULT_HAND, DEFAULT_SCENE)
    fields = {f.name for f in dataclasses.fields(RetargetConfig)}
    assert {"method", "eval_mode", "horizon", "threads"} <= fields


# --- one line and exit code 2 ------------------------------------------------------------------------
def test_cli_bad_scene_exits_2_with_one_line(tmp_path: Path) -> None:
    p = scene_file(tmp_path, size="big")
    r = subprocess.run(
        [sys.executable, "-m", "hand_retarget_ros.cli", "info", "--scene", str(p)],
        capture_output=True,
        text=True,
        env=dict(os.environ, MUJOCO_GL="egl"),
        timeout=120,
    )
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith("hand-retarget info: error:") and str(p) in lines[0] and "scene.object.size" in lines[0]


def test_cli_replay_rejects_a_negative_derived_weight(tmp_path: Path) -> None:
    """--w-task 1.5 leaves ω_pose = 1 - ω_task < 0: EnergyWeights refuses it before any bag is read."""
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "hand_retarget_ros.cli",
            "replay",
            str(tmp_path / "none.mcap"),
            "--w-task",
            "1.5",
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        env=dict(os.environ, MUJOCO_GL="egl"),
        timeout=120,
    )
    assert r.returncode == 2 and "w_pose must be a finite weight >= 0, got -0.5" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_node_with_a_bad_scene_yaml_exits_2_with_one_line(tmp_path: Path) -> None:
    p = scene_file(tmp_path, mass=-1.0)
    params = write_params(tmp_path / "sim.yaml", "sim_node", scene_yaml=str(p))
    rc_, out = run_node_process(
        "hand_retarget_ros.ros.nodes.sim_node", ros_env(), tmp_path / "sim.log", params, timeout=60
    )
    assert rc_ == 2, out
    errors = [ln for ln in out.splitlines() if "cannot start" in ln]
    assert len(errors) == 1 and str(p) in errors[0] and "scene.object.mass" in errors[0], out
    assert "Traceback" not in out, out


def test_run_node_exits_cleanly_from_an_exception_raised_during_shutdown() -> None:
    """The shutdown race seen in policy_node: SIGINT shuts the context down, then the executor raises from a
    subscription's take.  That is a clean exit (0); the same exception while the context is up is a fault."""

    def racing(node: Node) -> None:
        rclpy.shutdown()
        raise RuntimeError("Unable to convert call argument '0' to Python object")

    assert run_node(lambda: Node("shutdown_race_probe"), "shutdown_race_probe", [], spin=racing) == 0

    def failing(node: Node) -> None:
        raise RuntimeError("a fault while running")

    with pytest.raises(RuntimeError, match="a fault while running"):
        run_node(lambda: Node("fault_probe"), "fault_probe", [], spin=failing)
    assert not rclpy.ok()  # run_node shut its context down either way
