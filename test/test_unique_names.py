"""One of each: no class name is defined twice across hand_retarget_ros and hand_pose_estimator."""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGES = ("hand_retarget_ros", "hand_pose_estimator")


def class_definitions(root: Path = SRC) -> dict[str, list[str]]:
    """class name -> ``file:line`` of every class statement (any nesting) in the two packages."""
    found: dict[str, list[str]] = defaultdict(list)
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
            for node in ast.walk(tree):
                if isinstance(node, ast.ClassDef):
                    found[node.name].append(f"{path.relative_to(root)}:{node.lineno}")
    return found


def test_the_walk_sees_both_packages() -> None:
    found = class_definitions()
    assert "BagWriter" in found and "CameraFrame" in found  # one from each package
    assert len(found) > 30


def test_the_check_catches_a_duplicate(tmp_path: Path) -> None:
    for pkg, name in zip(PACKAGES, ("a.py", "b.py")):
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / name).write_text("class Frame:\n    pass\n")
    assert len(class_definitions(tmp_path)["Frame"]) == 2


def test_class_names_are_unique() -> None:
    dups = {name: where for name, where in class_definitions().items() if len(where) > 1}
    assert not dups, "class names defined more than once: " + "; ".join(
        f"{name} ({', '.join(where)})" for name, where in sorted(dups.items())
    )
