"""The configuration layer: strict YAML loading (ConfigError naming file + key path), configs that validate
themselves, each default written once, and one-line exit code 2 for config mistakes in nodes and the CLI."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from rclpy.exceptions import InvalidHandle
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
from hand_retarget_ros.launcher import GRAPH
from hand_retarget_ros.launcher.processes import node_command
from hand_retarget_ros.method import parameters as params
from hand_retarget_ros.method import replay_flags
from hand_retarget_ros.method.ik import IKConfig
from hand_retarget_ros.method.parameters import check_parameters, check_yaml
from hand_retarget_ros.method.pso import PSOConfig
from hand_retarget_ros.method.retarget import RetargetConfig
from hand_retarget_ros.model.energies import EnergyWeights
from hand_retarget_ros.model.hand_model import HandMapping
from hand_retarget_ros.model.intrinsics import Intrinsics
from hand_retarget_ros.model.scene import ObjectConfig, SceneConfig
from hand_retarget_ros.model.skeleton import CameraExtrinsics
from hand_retarget_ros.ros.nodes import run_node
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


def test_node_check_parameters_uses_the_table_and_the_core_configs() -> None:
    node_yaml = yaml.safe_load((CONFIG / "retarget_node.yaml").read_text())["retarget_node"]["ros__parameters"]
    s = load_scene()
    p = {
        **node_yaml,
        "camera_frame_id": s.camera_frame_id,
        "camera_position": s.camera.position.tolist(),
        "camera_quat_wxyz": s.camera.quat_wxyz.tolist(),
    }
    assert set(p) == set(params.NAMES) and check_parameters(p) is None
    # the table: ranges, choices, types, names
    assert check_parameters({**p, "w_task": -0.5}) == "w_task must be in [0, 1e+06], got -0.5"
    assert check_parameters({**p, "horizon": 0.0}) == "horizon must be in [0.001, 2], got 0.0"
    assert check_parameters({**p, "grip_offset": float("nan")}) == "grip_offset must be in [-1, 0.05], got nan"
    assert check_parameters({**p, "empty_behavior": "panic"}).startswith("empty_behavior must be one of task_only|")
    assert check_parameters({**p, "swarm": 2.5}) == "swarm must be an integer, got 2.5"
    assert check_parameters({**p, "swarm_size": 3}).startswith("unknown parameter(s) swarm_size; valid: hand_yaml")
    # the core configs' own checks
    assert check_parameters({**p, "w_task": 0.0, "w_pose": 0.0}).startswith("w_task + w_pose must be > 0")
    assert check_parameters({**p, "camera_quat_wxyz": [0.0] * 4}).startswith("camera_quat_wxyz must be")


def test_the_parameter_table_yields_the_core_defaults() -> None:
    """The table's defaults are the dataclasses' (each written once), and what the diagnostics list is what the
    optimiser holds."""
    defaults = {prm.name: prm.default for prm in params.TABLE if prm.default is not params.FROM_SCENE}
    assert repr(params.retarget_config(defaults)) == repr(RetargetConfig())  # repr: EnergyWeights holds an array
    assert params.budget_config(defaults) == params.BudgetConfig()
    cfg = params.retarget_config({**defaults, "swarm": 7, "verify_timestep": 0.0, "grip_offset": 0.01})
    listed = dict(params.config_values(cfg))
    assert (listed["swarm"], listed["verify_timestep"], listed["grip_offset"]) == ("7", "0", "0.01")
    assert cfg.verify_timestep is None and cfg.weights.grip_offset == 0.01
    assert set(listed) == {prm.name for prm in params.TABLE if prm.field} - {"method"}
    for prm in params.TABLE:  # every field the table names exists in the config
        obj = RetargetConfig()
        for part in prm.field.split(".") if prm.field else ():
            obj = getattr(obj, part)


def test_params_yamls_repeat_the_core_defaults_exactly() -> None:
    """config/*_node.yaml spell the defaults out for the reader; they must equal the table's."""
    node = check_yaml(CONFIG / "retarget_node.yaml")
    table = {prm.name: prm.default for prm in params.TABLE if prm.default is not params.FROM_SCENE}
    assert node == table
    # unset: 12 mm in the kinematic evaluation (the shipped default), the authors' 4 mm (EnergyWeights') in physics mode
    assert RetargetConfig(grip_offset=None).grip_offset == 0.012 == RetargetConfig().weights.grip_offset
    assert RetargetConfig(grip_offset=None, eval_mode="physics").grip_offset == EnergyWeights().grip_offset == 0.004
    for name in ("retarget_node", "sim_node", "camera_node"):
        p = yaml.safe_load((CONFIG / f"{name}.yaml").read_text())[name]["ros__parameters"]
        assert (p["hand_yaml"], p["scene_yaml"]) == (DEFAULT_HAND, DEFAULT_SCENE), name
    cam = yaml.safe_load((CONFIG / "camera_node.yaml").read_text())["camera_node"]["ros__parameters"]
    assert cam["frame_id"] == DEFAULT_CAMERA_FRAME == SCENE["camera"]["frame_id"]


def test_launcher_gives_an_int_override_the_params_files_float_type(tmp_path: Path) -> None:
    """ROS 2 refuses to set a double parameter from an integer, so ``teleop --param retarget_node:check_latency_ms:=50``
    (or a bench's ``--retarget-param``) reaches the node as 50.0; an int parameter, a string and a name the file does
    not hold stay as given, and an unreadable file changes nothing (the node reports it)."""
    given = {"check_latency_ms": 50, "swarm": 10, "method": "ik", "not_in_the_file": 3}
    cmd = node_command(GRAPH["retarget_node"], CONFIG, given)
    assert [cmd[i + 1] for i, a in enumerate(cmd) if a == "-p"] == [
        "check_latency_ms:=50.0",
        "swarm:=10",
        'method:="ik"',
        "not_in_the_file:=3",
    ]
    cmd = node_command(GRAPH["retarget_node"], tmp_path, given)  # no params file there
    assert "check_latency_ms:=50" in cmd


def test_check_yaml_names_the_file_and_the_problem(tmp_path: Path) -> None:
    bad = tmp_path / "retarget.yaml"
    for body, why in (
        ({"swarm": 0}, "swarm must be in [1, 10000], got 0"),
        ({"itertions": 5}, "unknown parameter(s) itertions"),
        ({"method": "dexpilot"}, "method must be one of ik|pso|hybrid"),
    ):
        bad.write_text(yaml.safe_dump({"retarget_node": {"ros__parameters": body}}))
        with pytest.raises(ValueError, match=re.escape(f"{bad}: {why}")):
            check_yaml(bad)
    bad.write_bytes(b"retarget_node: [\x00")
    with pytest.raises(ValueError, match=re.escape(str(bad))):
        check_yaml(bad)


def test_cli_replay_flags_come_from_the_table() -> None:
    parser = build_parser()
    a = parser.parse_args(["replay", "in.mcap"])
    expected = RetargetConfig()
    expected.weights.w_pose = 1.0 - expected.weights.w_task  # replay's ω_pose: 1 - ω_task
    assert repr(replay_flags.replay_config(a)) == repr(expected)
    assert (a.hand, a.scene) == (DEFAULT_HAND, DEFAULT_SCENE)
    a = parser.parse_args(["replay", "in.mcap", "--iters", "5", "--no-gating", "--w-task", "0.5", "--eval", "physics"])
    cfg = replay_flags.replay_config(a)
    assert (cfg.pso.iterations, cfg.pso.gating, cfg.weights.w_task, cfg.weights.w_pose) == (5, False, 0.5, 0.5)
    assert cfg.eval_mode == "physics" and cfg.pso.swarm == RetargetConfig().pso.swarm
    a = parser.parse_args(["replay", "in.mcap", "--verify-timestep", "0", "--release-frames", "3"])
    assert replay_flags.replay_config(a).verify_timestep is None and replay_flags.replay_config(a).release_frames == 3
    flagged = {prm.name for prm in params.TABLE if prm.flag}
    assert flagged == {prm.name for prm in params.TABLE if prm.field}  # every optimiser parameter has its flag


def test_cli_replay_flag_out_of_range_is_one_argparse_error() -> None:
    r = subprocess.run(
        [sys.executable, "-m", "hand_retarget_ros.cli", "replay", "in.mcap", "--swarm", "0"],
        capture_output=True,
        text=True,
        env=dict(os.environ, MUJOCO_GL="egl"),
        timeout=120,
    )
    assert r.returncode == 2 and "argument --swarm: must be in [1, 10000], got 0" in r.stderr, r.stderr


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


def test_run_node_destroys_a_node_whose_init_failed() -> None:
    """A node that raises a ConfigError after rclpy's Node.__init__ is destroyed by run_node (exit code 2),
    not left to the garbage collector after the context has shut down; by rclpy's destroy, not its own, which
    expects a whole node (the recorder's closes its bag)."""
    built: list[Node] = []
    own_destroy: list[str] = []

    class HalfBuilt(Node):
        def __init__(self) -> None:
            super().__init__("half_built_probe")
            built.append(self)
            raise ConfigError("half_built_probe: a bad parameter")

        def destroy_node(self) -> None:
            own_destroy.append(self.get_name())
            super().destroy_node()

    assert run_node(HalfBuilt, "half_built_probe", []) == 2
    assert len(built) == 1 and not own_destroy
    with pytest.raises(InvalidHandle):
        built[0].get_name()
    assert not rclpy.ok()
