"""Packaging for real ROS 2 installs: the launch file against setup.py and config/ (parsed with ast: the
launch packages have no wheel here), and a real `colcon build` of the package (colcon in its own cached
venv, .venv-colcon, with setuptools<80 as docs/contracts.md §6 says) whose install tree `ros2 run` and
ament_index resolve. package.xml against the imports and the requirement files (what `rosdep install` reads),
and requirements.lock against the requirement files and the environment the tests run in."""

from __future__ import annotations

import ast
import importlib.metadata as importlib_metadata
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml
from catkin_pkg.package import parse_package
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

from hand_retarget_ros.launcher import GRAPH, GT_TOPIC, SOURCES
from test_layering import ROS_PACKAGES, ROS_SUFFIXES

REPO = Path(__file__).resolve().parents[1]
LAUNCH = REPO / "launch" / "teleop.launch.py"
PACKAGE = "hand_retarget_ros"
#: docs/live_graph.md: the node executables
CONTRACT_EXECUTABLES = {
    "sim_node",
    "retarget_node",
    "recorder_node",
    "skeleton_player",
    "camera_node",
    "hpe_node",
    "policy_node",
    "foxglove_node",
}
COLCON_VENV = REPO / ".venv-colcon"
COLCON_REQUIREMENTS = ["colcon-common-extensions", "setuptools<80"]
LOCK = REPO / "requirements.lock"
#: the requirement files the lock pins (requirements-realsense.txt is hardware-only and stays unpinned)
LOCKED_REQUIREMENTS = (
    "requirements.txt",
    "requirements-ros.txt",
    "requirements-interfaces.txt",
    "requirements-test.txt",
    "requirements-bench.txt",
)
#: PyPI name -> its key in ros/rosdistro rosdep/python.yaml (exec_depend for requirements.txt, test_depend for
#: requirements-test.txt)
ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "pyyaml": "python3-yaml",
    "opencv-python-headless": "python3-opencv",
    "matplotlib": "python3-matplotlib",
    "tqdm": "python3-tqdm",
    "stable-baselines3": "python3-stable-baselines3-pip",
    "pytest": "python3-pytest",
    "catkin-pkg": "python3-catkin-pkg",
    "websockets": "python3-websockets",
}
#: requirements without a rosdep key (README "Using from ROS 2": pip installs them into the venv)
NO_ROSDEP_KEY = {
    "torch": "python.yaml has only python3-pytorch-pip, an end-of-life alias scheduled for removal",
    "mujoco": "no key",
    "rosbags": "no key",
    "mcap": "no key",
    "mcap-ros2-support": "no key",
    "gymnasium": "no key (ros-gazebo-gym ships its own python3-gymnasium-pip rule)",
    "minari": "no key",
    "sb3-contrib": "no key",
    "gymnasium-robotics": "no key",
    "ruff": "no key (a lint tool, not a runtime dependency)",
    "yourdfpy": "no key (python.yaml has python3-urdfpy-pip, another library)",
    "ray": "no key",
    "foxglove-sdk": "no key (python.yaml has none for the Foxglove SDK)",
}


def console_scripts() -> dict[str, str]:
    """name -> 'module:function' of setup.py's console_scripts (read with ast, setup.py is not run)."""
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for k, v in zip(node.keys, node.values):
                if isinstance(k, ast.Constant) and k.value == "console_scripts":
                    entries = [ast.literal_eval(e) for e in v.elts]
                    return {e.split("=")[0].strip(): e.split("=")[1].strip() for e in entries}
    raise AssertionError("no console_scripts in setup.py")


def launch_nodes() -> list[dict]:
    """Every launch_ros Node(...) of the launch file: package, executable, name, the params files it loads."""
    tree = ast.parse(LAUNCH.read_text())
    consts = {
        t.id: n.value.value
        for n in tree.body
        if isinstance(n, ast.Assign)
        for t in n.targets
        if isinstance(t, ast.Name) and isinstance(n.value, ast.Constant)
    }

    def value(expr: ast.expr):
        if isinstance(expr, ast.Constant):
            return expr.value
        if isinstance(expr, ast.Call) and getattr(expr.func, "id", None) == "LaunchConfiguration":
            return f"$({expr.args[0].value})"  # a launch argument
        if isinstance(expr, ast.Name):
            return consts.get(expr.id, expr.id)
        return None

    nodes = []
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and isinstance(call.func, ast.Name) and call.func.id == "Node":
            kw = {k.arg: k.value for k in call.keywords}
            yamls = (
                [
                    c.value
                    for c in ast.walk(kw["parameters"])
                    if isinstance(c, ast.Constant) and isinstance(c.value, str) and c.value.endswith(".yaml")
                ]
                if "parameters" in kw
                else []
            )
            nodes.append(
                {
                    "package": value(kw.get("package")),
                    "executable": value(kw.get("executable")),
                    "name": value(kw.get("name")),
                    "params": yamls,
                }
            )
    return nodes


def test_launch_file_matches_setup_py_and_config() -> None:
    tree = ast.parse(LAUNCH.read_text())
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)
    imports = {a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names}
    assert {"Node", "get_package_share_directory", "LaunchDescription"} <= imports
    nodes = launch_nodes()
    executables = {n["executable"] for n in nodes}
    scripts = console_scripts()
    # every node of both packages (the live graph's and the depth front end's), as hand-retarget teleop runs them
    node_scripts = {k for k, v in scripts.items() if ".nodes." in v}
    assert executables == node_scripts == CONTRACT_EXECUTABLES, (executables, node_scripts)
    assert {n.executable: f"{n.module}:main" for n in GRAPH} == {k: scripts[k] for k in node_scripts}
    # node names are launch arguments <executable>_name, each defaulting to the executable (NODES)
    names = next(
        ast.literal_eval(n.value)
        for n in tree.body
        if isinstance(n, ast.Assign) and any(getattr(t, "id", None) == "NODES" for t in n.targets)
    )
    assert set(names) == executables and len(names) == len(executables)
    for n in nodes:
        assert n["package"] == PACKAGE and n["name"] == f"$({n['executable']}_name)", n
        assert n["params"] == [f"{n['executable']}.yaml"], n  # joined onto the package share's config/
        params = yaml.safe_load((REPO / "config" / n["params"][0]).read_text())
        assert list(params) == [n["executable"]] and "ros__parameters" in params[n["executable"]], n
    for name in node_scripts:  # every entry point resolves to a main() (imports the node modules)
        module, func = scripts[name].split(":")
        r = subprocess.run(
            [sys.executable, "-c", f"import {module} as m; assert callable(m.{func})"],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 0, (name, r.stderr[-2000:])


def test_launcher_graph_table_matches_launch_file() -> None:
    """hand-retarget teleop's node table (hand_retarget_ros.launcher.GRAPH) starts what the launch file starts:
    the same executables with the same params files, each node's module the console script's, and the
    orders / roles the launcher relies on."""
    launch = {n["executable"]: n["params"] for n in launch_nodes()}
    scripts = console_scripts()
    assert set(GRAPH.names) == set(launch) == CONTRACT_EXECUTABLES
    for n in GRAPH:
        assert n.name == n.executable and launch[n.executable] == [n.params_file], n
        assert scripts[n.executable] == f"{n.module}:main", n
        assert (REPO / "config" / n.params_file).is_file(), n
    assert len({n.start for n in GRAPH if not n.stream}) == len([n for n in GRAPH if not n.stream])
    assert sorted(n.stop for n in GRAPH) == list(range(len(GRAPH.nodes)))
    # the stream stops first, the sim (whose last poses the recorder records) last
    assert GRAPH.stop_order()[:2] == ("skeleton_player", "camera_node") and GRAPH.stop_order()[-1] == "sim_node"
    for source in SOURCES:  # exactly one stream per source, started after everything it feeds
        nodes = GRAPH.for_run(source, record=True)
        stream = {"skeleton": "skeleton_player", "policy": "policy_node"}.get(source, "camera_node")
        assert [n.name for n in nodes if n.stream] == [stream], source
        assert nodes[-1].stream and "recorder_node" in [n.name for n in nodes]
        assert "recorder_node" not in [n.name for n in GRAPH.for_run(source, record=False)]
        assert "foxglove_node" not in [n.name for n in nodes]
        assert "foxglove_node" in [n.name for n in GRAPH.for_run(source, record=False, foxglove=True)]
    # what the recorder records without the camera's ground truth: config/recorder_node.yaml's default topics
    defaults = yaml.safe_load((REPO / "config" / "recorder_node.yaml").read_text())["recorder_node"]["ros__parameters"]
    for source in ("skeleton", "file", "realsense"):
        assert list(GRAPH.recorded_topics(source)) == defaults["topics"], source
    assert set(GRAPH.recorded_topics("synthetic")) == set(defaults["topics"]) | {GT_TOPIC}


def _colcon() -> Path:
    """colcon in a dedicated venv (created once, then cached): the test venv keeps its setuptools."""
    colcon = COLCON_VENV / "bin" / "colcon"
    stamp = COLCON_VENV / ".installed"
    if colcon.exists() and stamp.exists():
        return colcon
    subprocess.run([sys.executable, "-m", "venv", "--clear", str(COLCON_VENV)], check=True, timeout=300)
    r = subprocess.run(
        [str(COLCON_VENV / "bin" / "pip"), "install", "-q", *COLCON_REQUIREMENTS],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, f"cannot install colcon into {COLCON_VENV}:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    stamp.write_text("\n".join(COLCON_REQUIREMENTS) + "\n")
    return colcon


def test_colcon_build_installs_ros2_run_layout() -> None:
    colcon = _colcon()
    with tempfile.TemporaryDirectory(prefix="hand_retarget_colcon_") as tmp:
        base = Path(tmp)
        env = {k: v for k, v in os.environ.items() if not k.startswith(("AMENT_", "COLCON_", "PYTHON"))}
        r = subprocess.run(
            [
                str(colcon),
                "--log-base",
                str(base / "log"),
                "build",
                "--packages-select",
                PACKAGE,
                "--base-paths",
                ".",
                "--build-base",
                str(base / "build"),
                "--install-base",
                str(base / "install"),
                "--event-handlers",
                "console_direct-",
            ],
            cwd=REPO,
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert r.returncode == 0, f"colcon build failed:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
        prefix = base / "install" / PACKAGE
        lib = prefix / "lib" / PACKAGE
        for exe in CONTRACT_EXECUTABLES | {"hand-retarget"}:
            assert (lib / exe).is_file() and os.access(lib / exe, os.X_OK), f"{lib / exe} missing"
        share = prefix / "share" / PACKAGE
        assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()
        for rel in (
            "package.xml",
            "launch/teleop.launch.py",
            "config/fastdds_profile.xml",
            "config/scene.yaml",
            "config/hands/mpl_right.yaml",
            "urdf/mpl_right.urdf",
            "models/grasp_policy.pt",
            "models/grasp_policy.json",
            *(f"config/{e}.yaml" for e in CONTRACT_EXECUTABLES),
        ):
            assert (share / rel).is_file(), f"{share / rel} not installed"
        # what `ros2 run` / get_package_share_directory see after `source install/setup.bash`
        probe = (
            "from ament_index_python.packages import get_package_prefix, get_package_share_directory as g; "
            f'print(g("{PACKAGE}")); print(get_package_prefix("{PACKAGE}"))'
        )
        r = subprocess.run(
            [sys.executable, "-c", probe],
            env=dict(os.environ, AMENT_PREFIX_PATH=str(prefix)),
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert r.returncode == 0, r.stderr
        assert r.stdout.split() == [str(share), str(prefix)]


def requirements(name: str) -> list[Requirement]:
    """The requirements of one requirement file of the repository (comments and blank lines skipped)."""
    lines = ((REPO / name).read_text().splitlines()) if (REPO / name).is_file() else []
    return [Requirement(line.split(" #")[0].strip()) for line in lines if line.strip() and not line.startswith("#")]


def ros_imports() -> dict[str, list[str]]:
    """Top-level ROS package -> the files of src/ and launch/ that import it (module or function level)."""
    found: dict[str, list[str]] = {}
    for path in sorted([*(REPO / "src").rglob("*.py"), *(REPO / "launch").glob("*.py")]):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for top in {n.split(".")[0] for n in names}:
                if top in ROS_PACKAGES or top.endswith(ROS_SUFFIXES):
                    found.setdefault(top, []).append(str(path.relative_to(REPO)))
    return found


def test_package_xml_is_valid_format_3() -> None:
    """catkin_pkg parses package.xml as format 3 without warnings and validates it; name, version and
    build type agree with setup.py."""
    warnings: list[str] = []
    pkg = parse_package(str(REPO / "package.xml"), warnings=warnings)
    assert pkg.package_format == 3 and not warnings, warnings
    pkg.validate()
    assert pkg.name == PACKAGE and pkg.get_build_type() == "ament_python"
    setup_kw = {
        k.arg: k.value.value
        for n in ast.walk(ast.parse((REPO / "setup.py").read_text()))
        if isinstance(n, ast.Call) and getattr(n.func, "id", None) == "setup"
        for k in n.keywords
        if isinstance(k.value, ast.Constant)
    }
    assert pkg.version == setup_kw["version"] and pkg.licenses == [setup_kw["license"]]
    names = [d.name for d in pkg.exec_depends + pkg.test_depends]
    assert len(names) == len(set(names)), "a dependency is declared twice"


def test_every_imported_ros_package_is_an_exec_depend() -> None:
    imported = ros_imports()
    assert {"rclpy", "launch", "launch_ros", "sensor_msgs"} <= set(imported), imported  # the scan finds them
    declared = {d.name for d in parse_package(str(REPO / "package.xml")).exec_depends}
    missing = {k: v[:3] for k, v in imported.items() if k not in declared}
    assert not missing, f"imported but not an <exec_depend> of package.xml: {missing}"


def test_every_python_requirement_has_its_rosdep_key_or_an_exception() -> None:
    """requirements.txt -> <exec_depend>, requirements-test.txt -> <test_depend> by their rosdep keys, or the
    requirement is in NO_ROSDEP_KEY; and package.xml declares no python3-* key that no requirement explains."""
    pkg = parse_package(str(REPO / "package.xml"))
    declared = {
        "requirements.txt": {d.name for d in pkg.exec_depends},
        "requirements-test.txt": {d.name for d in pkg.test_depends},
    }
    wanted: set[str] = set()
    named: set[str] = set()
    for name, deps in declared.items():
        for req in requirements(name):
            key = canonicalize_name(req.name)
            named.add(key)
            assert key in ROSDEP_KEYS or key in NO_ROSDEP_KEY, f"{name}: {req.name} has no rosdep key or exception"
            if key in ROSDEP_KEYS:
                wanted.add(ROSDEP_KEYS[key])
                assert ROSDEP_KEYS[key] in deps, f"{name}: {req.name} -> {ROSDEP_KEYS[key]} not in package.xml"
    assert not (set(ROSDEP_KEYS) | set(NO_ROSDEP_KEY)) - named, "a key or exception for a requirement that is gone"
    python_keys = {d for deps in declared.values() for d in deps if d.startswith("python3-")}
    assert python_keys == wanted, python_keys ^ wanted
    for req in requirements("requirements-ros.txt"):  # the wheels of what package.xml's ROS names are
        assert req.name.startswith("ros-jazzy-"), f"requirements-ros.txt holds ros-jazzy-* wheels only: {req}"
    assert not [r for r in requirements("requirements.txt") if r.name.startswith("ros-")], "ROS wheels belong in -ros"


def test_lock_pins_every_requirement() -> None:
    """requirements.lock pins (==, no extras) every package the requirement files name, within their
    specifiers; what the tests run with here is what it pins; the Makefile installs through it."""
    pins: dict[str, Version] = {}
    for line in LOCK.read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        req = Requirement(line)
        specs = list(req.specifier)
        assert not req.extras and not req.marker and len(specs) == 1 and specs[0].operator == "==", line
        assert canonicalize_name(req.name) == req.name and req.name not in pins, f"not canonical or twice: {line}"
        pins[req.name] = Version(specs[0].version)
    assert len(pins) > 50, "the lock holds the whole closure, not just the direct requirements"
    for name in LOCKED_REQUIREMENTS:
        reqs = requirements(name)
        assert reqs, name
        for req in reqs:
            key = canonicalize_name(req.name)
            assert key in pins, f"{name}: {req.name} is not pinned in requirements.lock (run `make lock`)"
            assert req.specifier.contains(pins[key], prereleases=True), f"{name}: {req} vs lock {pins[key]}"
    for req in requirements("requirements.txt") + requirements("requirements-test.txt"):
        key = canonicalize_name(req.name)
        installed = Version(importlib_metadata.version(req.name)).public
        assert installed == str(pins[key]), f"{req.name} {installed} installed, {pins[key]} locked (`make lock`?)"
    makefile = (REPO / "Makefile").read_text()
    assert "LOCK := requirements.lock" in makefile
    for target in ("$(STAMP):", "bench-deps:"):  # the venv's installs and the benchmark extras go through the lock
        rule = makefile[makefile.index("\n" + target) + 1 :].split("\n\n")[0].splitlines()
        assert target != "$(STAMP):" or "$(LOCK)" in rule[0], f"the lock is not a stamp dependency: {rule[0]}"
        installs = [line.strip() for line in rule[1:] if "$(PIP) install" in line and "-e ." not in line]
        assert installs and all("-c $(LOCK)" in line for line in installs), (target, installs)
