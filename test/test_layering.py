"""Import layering of the source tree (docs/contracts.md §1), checked on the AST: nothing is imported.

Module names come from the file paths: ``src/<pkg>/a/b.py`` is ``<pkg>.a.b`` (``__init__.py``: the package);
``bench/x.py`` and ``test/x.py`` are ``bench.x`` and ``test.x``. Relative imports are resolved against the
importing module; ``from p import n`` counts as an import of ``p.n`` when that is a module of the tree.

The tree (docs/architecture.md):

* library  -- ``hand_retarget_ros`` but ``ros/``, ``launcher/`` and ``cli/``: config, validation, topics, model/,
  method/, bags/, episodes/, viz/ (numpy, MuJoCo, rosbags; no ROS graph);
* ros      -- ``hand_retarget_ros.ros`` and below: the message conversions and the rclpy nodes;
* launcher -- ``hand_retarget_ros.launcher`` and below (the pip-only launcher; starts nodes);
* cli      -- ``hand_retarget_ros.cli`` and below;
* hpe / gail -- ``hand_pose_estimator`` / ``gail_policy``; their ``nodes`` subpackages are hpe-nodes / gail-nodes.

Rules (each failure message names file:line, the rule and what to do):

a) the library imports no ROS Python package (:data:`ROS_PACKAGES`, any ``*_msgs`` / ``*_srvs`` /
   ``*_interfaces``), none of ros / launcher / cli, and neither hand_pose_estimator nor gail_policy; the
   non-node modules of hand_pose_estimator and gail_policy import no ROS package either. ``ament_index_python``
   is a plain package-share lookup without a ROS graph; it is allowed in the config lookup only
   (:data:`AMENT_INDEX_ALLOWED`).
b) hand_pose_estimator and gail_policy import from ``hand_retarget_ros`` only the library; their ``nodes`` may also
   import ``ros/``. ``ros/`` imports neither of them: only launcher/ and cli/ join all three packages.
c) nothing in src/ or bench/ imports a cli module except the cli modules themselves (tests may: they test it).
d) no private name (one leading underscore, not a dunder) is imported across modules: ``from x import _y``,
   ``import x._y``; over src/, bench/ and test/.
e) no import cycles between the modules of src/ (module-level and function-level imports alike).
f) function-level imports (any import not at module level: inside a def or a class) over src/, bench/ and test/:
   at most :data:`MAX_FUNCTION_IMPORTS`, each of a module in :data:`HEAVY_OPTIONAL` (or below it), each with a
   one-line reason comment on the same line or the line above (e.g. ``# heavy optional: torch``). Heavy = costs
   seconds or hundreds of MB to import (torch); optional = not in requirements.txt (pyrealsense2, dex_retargeting);
   a GL context module must be imported after ``MUJOCO_GL`` is chosen. A module of the tree counts as heavy too
   when its module-level imports reach a :data:`HEAVY_OPTIONAL` module, directly or through other modules of the
   tree imported at their module level (:func:`heavy_first_party`; e.g. ``hand_pose_estimator.estimator``, which
   imports torch at its top): importing it lazily is what keeps torch out of a light import path (the CLI).
g) no folder of src/ holds more than :data:`MAX_MODULES_PER_FOLDER` (15) modules, ``__init__`` not counted;
h) no file of src/ is over :data:`MAX_LINES_PER_FILE` (500) lines.

``python test/test_layering.py --report`` prints the counts (cycles, function-level imports, cli importers, ...).
"""

from __future__ import annotations

import ast
import os
import re
import sys
from collections import Counter
from dataclasses import dataclass, field
from functools import cache
from itertools import pairwise
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
TREES = ("src", "bench", "test")

#: top-level ROS 2 Python packages the core must not import (plus any *_msgs, *_srvs, *_interfaces)
ROS_PACKAGES = frozenset(
    {
        "rclpy",
        "rcl_interfaces",
        "builtin_interfaces",
        "std_srvs",
        "launch",
        "launch_ros",
        "launch_testing",
        "rosidl_runtime_py",
        "rosidl_parser",
        "rosbag2_py",
        "ros2cli",
        "tf2_ros",
        "message_filters",
        "rosgraph_msgs",
        "ament_index_python",
    }
)
ROS_SUFFIXES = ("_msgs", "_srvs", "_interfaces")
#: core modules that may use ament_index_python: the package-share lookup of config files
AMENT_INDEX_ALLOWED = frozenset({"hand_retarget_ros.config", "hand_retarget_ros.model.hand_model"})

#: function-level imports may only import these (or their submodules)
HEAVY_OPTIONAL = frozenset(
    {
        "torch",
        "torchvision",  # heavy: seconds and hundreds of MB
        "matplotlib",  # heavy, bench/plots only
        "pyrealsense2",  # optional: requirements-realsense.txt
        "dex_retargeting",  # optional: requirements-bench.txt
        "ray",  # heavy: seconds to import, and only the batch paths (--workers N, --ray) use it
        # GL contexts: chosen after MUJOCO_GL is set, and a missing backend must not break `import mujoco`
        "mujoco.egl",
        "mujoco.osmesa",
        "mujoco.glfw",
        "mujoco.cgl",
        "mujoco.rendering",
        "mujoco.viewer",
    }
)
MAX_FUNCTION_IMPORTS = 21  # 21st: ray, imported only where a batch runs on it (hand_retarget_ros.batch.runner)


@dataclass(frozen=True)
class Imp:
    """One imported module (``names``: the names of a ``from`` import, empty for ``import x``)."""

    file: str  # path relative to the repository root
    line: int
    importer: str  # module name of the importing file
    target: str  # absolute module name (resolved)
    names: tuple[str, ...]
    function_level: bool
    comment_ok: bool  # a comment on the same line or the line above


@dataclass
class Tree:
    modules: dict[str, Path] = field(default_factory=dict)  # module name -> file
    imports: list[Imp] = field(default_factory=list)


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[0] == "src":
        parts = parts[1:]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def _resolve(importer: str, is_pkg: bool, level: int, module: str | None) -> str:
    if level == 0:
        return module or ""
    base = importer.split(".") if is_pkg else importer.split(".")[:-1]
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


class _Visitor(ast.NodeVisitor):
    def __init__(self, rel: str, importer: str, is_pkg: bool, lines: list[str], modules: dict[str, Path]):
        self.rel, self.importer, self.is_pkg, self.lines, self.modules = rel, importer, is_pkg, lines, modules
        self.depth = 0
        self.out: list[Imp] = []

    def _scoped(self, node: ast.AST) -> None:
        self.depth += 1
        self.generic_visit(node)
        self.depth -= 1

    visit_FunctionDef = visit_AsyncFunctionDef = visit_ClassDef = _scoped

    def _comment_ok(self, node: ast.stmt) -> bool:
        after = self.lines[node.end_lineno - 1][node.end_col_offset :]
        above = self.lines[node.lineno - 2].strip() if node.lineno >= 2 else ""
        return "#" in after or above.startswith("#")

    def _add(self, node: ast.stmt, target: str, names: tuple[str, ...]) -> None:
        self.out.append(
            Imp(self.rel, node.lineno, self.importer, target, names, self.depth > 0, self._comment_ok(node))
        )

    def visit_Import(self, node: ast.Import) -> None:
        for a in node.names:
            self._add(node, a.name, ())

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        base = _resolve(self.importer, self.is_pkg, node.level, node.module)
        if base == "__future__":
            return
        plain = []
        for a in node.names:
            sub = f"{base}.{a.name}"
            if sub in self.modules:  # `from pkg import submodule`
                self._add(node, sub, ())
            else:
                plain.append(a.name)
        if plain or not node.names:
            self._add(node, base, tuple(plain))


@cache  # one scan per process: every rule reads the same tree
def scan() -> Tree:
    tree = Tree()
    files = [p for t in TREES if (ROOT / t).is_dir() for p in sorted((ROOT / t).rglob("*.py"))]
    files = [p for p in files if "__pycache__" not in p.parts]
    for p in files:
        tree.modules[module_name(p)] = p
    for p in files:
        src = p.read_text()
        v = _Visitor(str(p.relative_to(ROOT)), module_name(p), _is_package(p), src.splitlines(), tree.modules)
        v.visit(ast.parse(src, filename=str(p)))
        tree.imports.extend(v.out)
    return tree


# ---- classification -------------------------------------------------------------------------------------------


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


LIBRARY_OUT = ("hand_retarget_ros.ros", "hand_retarget_ros.launcher", "hand_retarget_ros.cli")
OTHER_PACKAGES = ("hand_pose_estimator", "gail_policy")


def kind(module: str) -> str:
    """library | ros | launcher | cli (hand_retarget_ros); hpe | hpe-nodes; gail | gail-nodes; other."""
    top = module.split(".")[0]
    if top == "hand_retarget_ros":
        for k, prefix in zip(("ros", "launcher", "cli"), LIBRARY_OUT, strict=True):
            if _under(module, prefix):
                return k
        return "library"
    if top in OTHER_PACKAGES:
        short = "hpe" if top == "hand_pose_estimator" else "gail"
        return f"{short}-nodes" if _under(module, f"{top}.nodes") else short
    return "other"


def is_ros(target: str) -> bool:
    top = target.split(".")[0]
    return top in ROS_PACKAGES or top.endswith(ROS_SUFFIXES)


def _where(i: Imp) -> str:
    return f"{i.file}:{i.line}: `{i.importer}` imports `{i.target}`"


# ---- rules ----------------------------------------------------------------------------------------------------


def rule_a(tree: Tree) -> list[str]:
    """The library imports no ROS package, none of ros/ launcher/ cli/, and neither hand_pose_estimator nor
    gail_policy; the core modules of those two packages (outside their nodes) import no ROS package either."""
    bad = []
    for i in tree.imports:
        k = kind(i.importer)
        if k not in ("library", "hpe", "gail") or not i.file.startswith("src/"):
            continue
        if is_ros(i.target):
            if i.target.split(".")[0] == "ament_index_python" and i.importer in AMENT_INDEX_ALLOWED:
                continue
            bad.append(
                f"{_where(i)}: rule a (the library imports no ROS package): move the ROS code into ros/ (a node "
                f"or the message conversions); the library takes and returns numpy / dataclasses"
            )
        elif k == "library" and kind(i.target) in ("ros", "launcher", "cli", "hpe", "hpe-nodes", "gail", "gail-nodes"):
            bad.append(
                f"{_where(i)}: rule a (the library imports no {kind(i.target)} module): move what the library needs "
                f"into it, or move this code out of the library"
            )
    return bad


def rule_b(tree: Tree) -> list[str]:
    """hand_pose_estimator and gail_policy use the library and (their nodes) ros/ of hand_retarget_ros, never
    its launcher or cli; ros/ imports neither of them (only the launcher and the CLI join all three packages)."""
    bad = []
    for i in tree.imports:
        k, tk = kind(i.importer), kind(i.target)
        if k in ("hpe", "gail", "hpe-nodes", "gail-nodes") and _under(i.target, "hand_retarget_ros"):
            if tk == "library" or (tk == "ros" and k.endswith("-nodes")):
                continue
            allowed = "the library and ros/" if k.endswith("-nodes") else "the library"
            bad.append(
                f"{_where(i)}: rule b ({i.importer.split('.')[0]} uses only {allowed} of hand_retarget_ros; "
                f"`{i.target}` is {tk}): move what it needs into the library"
            )
        elif k == "ros" and tk in ("hpe", "hpe-nodes", "gail", "gail-nodes"):
            bad.append(
                f"{_where(i)}: rule b (ros/ imports neither hand_pose_estimator nor gail_policy; only launcher/ "
                f"and cli/ join the packages): move the shared code into the library"
            )
    return bad


def rule_c(tree: Tree) -> list[str]:
    return [
        f"{_where(i)}: rule c (nothing imports the CLI but the CLI): move the shared code into the library "
        f"(or the launcher) and import it from there"
        for i in tree.imports
        if kind(i.target) == "cli" and kind(i.importer) != "cli" and not i.file.startswith("test/")
    ]


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def rule_d(tree: Tree) -> list[str]:
    bad = []
    for i in tree.imports:
        priv = [n for n in i.names if _private(n)] + [p for p in i.target.split(".") if _private(p)]
        if priv:
            bad.append(
                f"{_where(i)} {', '.join(priv)}: rule d (no private name across modules): make it public "
                f"(drop the underscore, document it) or keep the use inside its module"
            )
    return bad


def module_graph(tree: Tree) -> dict[str, set[str]]:
    src = {m for m, p in tree.modules.items() if p.is_relative_to(SRC)}
    g: dict[str, set[str]] = {m: set() for m in src}
    for i in tree.imports:
        if i.importer in src and i.target in src and i.target != i.importer:
            g[i.importer].add(i.target)
    return g


def cycles(g: dict[str, set[str]]) -> list[tuple[list[str], list[str]]]:
    """(one cycle a -> ... -> a, the whole component) per strongly connected component of more than one module
    (Tarjan; the cycle is a shortest one through the component's first module)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    sccs: list[list[str]] = []
    counter = [0]

    def strong(v: str) -> None:  # recursion depth = module count (~60), fine
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(g[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                sccs.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            strong(v)
    out = []
    for comp in sorted(sccs):
        members = set(comp)
        start = comp[0]
        # shortest path back to start inside the component (BFS)
        prev: dict[str, str] = {}
        frontier = [start]
        found = None
        while frontier and found is None:
            nxt = []
            for v in frontier:
                for w in sorted(g[v] & members):
                    if w == start:
                        found = v
                        break
                    if w not in prev:
                        prev[w] = v
                        nxt.append(w)
                if found is not None:
                    break
            frontier = nxt
        path = [start]
        v = found
        while v is not None and v != start:
            path.insert(1, v)
            v = prev.get(v)
        out.append((path + [start], comp))
    return out


def _describe(cycle: list[str], comp: list[str]) -> str:
    text = " -> ".join(cycle)
    return text + (f" (component of {len(comp)}: {', '.join(comp)})" if len(comp) > len(cycle) - 1 else "")


def mutual_pairs(g: dict[str, set[str]], members: set[str] | None = None) -> list[tuple[str, str]]:
    """Pairs of modules that import each other (the shortest cycles)."""
    return sorted(
        (a, b) for a in g for b in g[a] if a < b and a in g.get(b, ()) and (members is None or {a, b} <= members)
    )


def rule_e(tree: Tree) -> list[str]:
    g = module_graph(tree)
    bad = []
    for chain, comp in cycles(g):
        lines = []
        for a, b in pairwise(chain):
            hit = next(i for i in tree.imports if i.importer == a and i.target == b)
            lines.append(f"{hit.file}:{hit.line} ({a} -> {b}{', function-level' if hit.function_level else ''})")
        extra = ""
        mutual = mutual_pairs(g, set(comp))
        if mutual and len(chain) > 3:
            extra += "; mutual imports: " + ", ".join(f"{a} <-> {b}" for a, b in mutual)
        bad.append(
            f"rule e (no import cycles): {_describe(chain, comp)}{extra}; edges: {'; '.join(lines)}. Break it: "
            f"move the shared code into a module both can import"
        )
    return bad


def function_imports(tree: Tree) -> list[Imp]:
    return [i for i in tree.imports if i.function_level]


def _heavy_optional(target: str) -> bool:
    return any(_under(target, h) for h in HEAVY_OPTIONAL)


def _loaded(tree: Tree, target: str) -> list[str]:
    """The modules of the tree that importing ``target`` runs: it and its packages (``a.b.c``: ``a``, ``a.b``)."""
    parts = target.split(".")
    return [m for m in (".".join(parts[:k]) for k in range(1, len(parts) + 1)) if m in tree.modules]


def heavy_first_party(tree: Tree) -> dict[str, str]:
    """Module of the tree -> the :data:`HEAVY_OPTIONAL` module that importing it imports: one of its own
    module-level imports, or (transitively) one of a module of the tree it imports at its module level."""
    deps: dict[str, set[str]] = {m: set() for m in tree.modules}
    heavy: dict[str, str] = {}
    for i in tree.imports:
        if i.function_level:
            continue
        if _heavy_optional(i.target):
            heavy.setdefault(i.importer, i.target)
        for m in _loaded(tree, i.target):
            if m != i.importer:
                deps[i.importer].add(m)
    changed = True
    while changed:  # fixpoint: ~100 modules, a few rounds
        changed = False
        for m, ds in deps.items():
            if m in heavy:
                continue
            reached = next((heavy[d] for d in sorted(ds) if d in heavy), None)
            if reached is not None:
                heavy[m] = reached
                changed = True
    return heavy


def _heavy(tree: Tree, target: str, heavy: dict[str, str]) -> bool:
    return _heavy_optional(target) or any(m in heavy for m in _loaded(tree, target))


def rule_f(tree: Tree) -> list[str]:
    fi = function_imports(tree)
    heavy = heavy_first_party(tree)
    bad = []
    if len(fi) > MAX_FUNCTION_IMPORTS:
        bad.append(
            f"rule f: {len(fi)} function-level imports, at most {MAX_FUNCTION_IMPORTS}: move the others to the "
            f"module top (the listed ones below)"
        )
    for i in fi:
        if not _heavy(tree, i.target, heavy):
            bad.append(
                f"{_where(i)} inside a function: rule f (function-level imports only for a heavy optional "
                f"module, test_layering.HEAVY_OPTIONAL): import it at the module top"
            )
        elif not i.comment_ok:
            bad.append(
                f"{_where(i)} inside a function: rule f (give the reason in a one-line comment on the line "
                f"above or the same line, e.g. `# heavy optional: {i.target.split('.')[0]}`)"
            )
    return bad


def _fail(problems: list[str]) -> None:
    if problems:
        raise AssertionError(f"{len(problems)} problem(s):\n  " + "\n  ".join(problems))


# ---- tests ----------------------------------------------------------------------------------------------------


def test_scanner_resolves_modules_and_relative_imports():
    tree = scan()
    assert "hand_retarget_ros.model.skeleton" in tree.modules and "hand_pose_estimator.nodes" in tree.modules
    hit = [
        i
        for i in tree.imports
        if i.file == "src/hand_retarget_ros/model/hand_model.py"
        and i.target == "hand_retarget_ros.model.skeleton"
        and not i.function_level
    ]
    assert hit, (
        "`from hand_retarget_ros.model import skeleton as sk` in hand_model.py should resolve to "
        "hand_retarget_ros.model.skeleton"
    )
    assert _resolve("a.b.c", False, 2, "d") == "a.d" and _resolve("a.b", True, 1, None) == "a.b"
    assert kind("hand_retarget_ros.cli.teleop") == "cli" and kind("hand_retarget_ros.ros.nodes.sim_node") == "ros"
    assert kind("hand_retarget_ros.model.skeleton") == "library" and kind("hand_retarget_ros.ros.convert") == "ros"
    assert kind("gail_policy.nodes.policy_node") == "gail-nodes" and kind("hand_pose_estimator.estimator") == "hpe"
    assert is_ros("sensor_msgs.msg") and not is_ros("numpy")
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [(["a", "b", "c", "a"], ["a", "b", "c"])]
    assert mutual_pairs({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [("a", "b")]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_a_the_library_imports_no_ros_nor_the_other_packages():
    _fail(rule_a(scan()))


def test_b_the_other_packages_use_the_library_and_ros_only():
    _fail(rule_b(scan()))


def test_c_nothing_imports_the_cli():
    _fail(rule_c(scan()))


MAX_MODULES_PER_FOLDER = 15


def test_g_no_folder_holds_more_than_15_modules():
    """A folder of src/ holds at most MAX_MODULES_PER_FOLDER modules (``__init__`` not counted): more is a
    subpackage waiting to be named."""
    per = Counter(p.parent for p in SRC.rglob("*.py") if p.name != "__init__.py" and "__pycache__" not in p.parts)
    bad = [f"{d.relative_to(ROOT)}: {n} modules" for d, n in sorted(per.items()) if n > MAX_MODULES_PER_FOLDER]
    _fail(bad)


MAX_LINES_PER_FILE = 500


def test_h_no_file_of_src_is_over_500_lines():
    """A file of src/ holds at most MAX_LINES_PER_FILE lines: more is several ideas in one place."""
    long = {
        p: len(p.read_text(encoding="utf-8").splitlines()) for p in SRC.rglob("*.py") if "__pycache__" not in p.parts
    }
    _fail([f"{p.relative_to(ROOT)}: {n} lines" for p, n in sorted(long.items()) if n > MAX_LINES_PER_FILE])


def test_d_no_private_names_across_modules():
    _fail(rule_d(scan()))


def test_e_no_import_cycles():
    _fail(rule_e(scan()))


def test_f_function_level_imports():
    _fail(rule_f(scan()))


def test_f_heavy_first_party_modules():
    """The estimator and the network import torch at their top (so a lazy import of them is a lazy torch);
    the CLI and the training module's top do not (``hand-retarget --help`` stays free of torch)."""
    heavy = heavy_first_party(scan())
    assert heavy.get("hand_pose_estimator.network") == "torch"
    assert heavy.get("hand_pose_estimator.estimator") == "torch"  # through its own `import torch`
    assert heavy.get("hand_pose_estimator.nodes.hpe_node") == "torch"
    for light in (
        "hand_retarget_ros.cli",
        "hand_pose_estimator.train",
        "hand_pose_estimator.operator.synth_bag",
        "hand_pose_estimator.datasets",
        "hand_retarget_ros.launcher",
    ):
        assert light not in heavy, f"{light} imports {heavy.get(light)} at module level (through the tree)"


#: a citation of the design document that is not in the repository (the contracts are in docs/contracts.md)
_DESIGN_CITATION = re.compile(r"DESIGN(?:\.md)?\s*\u00a7")
_DOC_SUFFIXES = (".py", ".md", ".yaml", ".yml", ".xml", ".cfg", ".toml", ".txt", ".sh")


def test_no_citations_of_the_missing_design_document():
    skip = {".git", ".venv", ".venv-colcon", "build", "install", "log", "out", "__pycache__"}
    assert _DESIGN_CITATION.search("see DESIGN.md \u00a74") and _DESIGN_CITATION.search("(DESIGN \u00a73)")
    bad = []
    files = []
    for top, dirs, names in os.walk(ROOT):
        dirs[:] = sorted(d for d in dirs if d not in skip and not d.startswith(".venv"))
        files += [Path(top) / n for n in sorted(names) if n.endswith(_DOC_SUFFIXES) or n == "Makefile"]
    for p in files:
        rel = p.relative_to(ROOT)
        for n, line in enumerate(p.read_text(errors="replace").splitlines(), 1):
            if _DESIGN_CITATION.search(line):
                bad.append(
                    f"{rel}:{n}: cites the design document, which is not in the repository: cite the "
                    f"section of docs/contracts.md (or another docs/*.md) instead"
                )
    _fail(bad)


def report() -> None:
    tree = scan()
    fi = function_imports(tree)
    print(
        f"modules scanned: {len(tree.modules)} ({sum(1 for p in tree.modules.values() if p.is_relative_to(SRC))}"
        f" in src/), imports: {len(tree.imports)}"
    )
    g = module_graph(tree)
    cyc = cycles(g)
    print(f"import cycles (src/, one per strongly connected component): {len(cyc)}")
    for chain, comp in cyc:
        print("  " + _describe(chain, comp))
    mutual = mutual_pairs(g)
    print(f"mutually importing module pairs: {len(mutual)}: " + ", ".join(f"{a} <-> {b}" for a, b in mutual))
    per_tree = Counter(i.file.split("/")[0] for i in fi)
    hf = heavy_first_party(tree)
    print(
        f"function-level imports: {len(fi)} ("
        + ", ".join(f"{t} {per_tree.get(t, 0)}" for t in TREES)
        + f"; limit {MAX_FUNCTION_IMPORTS}); not heavy/optional: {sum(not _heavy(tree, i.target, hf) for i in fi)}; "
        f"without a reason comment: {sum(not i.comment_ok for i in fi)}"
    )
    via = sorted({i.target for i in fi if not _heavy_optional(i.target) and _heavy(tree, i.target, hf)})
    print(
        f"  of modules of the tree that import a heavy optional one at their top: {len(via)}: "
        + ", ".join(f"{m} ({next(hf[p] for p in _loaded(tree, m) if p in hf)})" for m in via)
    )
    per_mod = Counter(i.target.split(".")[0] for i in fi)
    print("  by imported package: " + ", ".join(f"{m} {n}" for m, n in per_mod.most_common()))
    cli_imp = sorted({i.importer for i in tree.imports if kind(i.target) == "cli" and kind(i.importer) != "cli"})
    print(f"modules importing the CLI (outside it): {len(cli_imp)}: {', '.join(cli_imp)}")
    up = sorted(
        {
            i.importer
            for i in tree.imports
            if _under(i.target, "hand_pose_estimator") and kind(i.importer) in ("library", "ros")
        }
    )
    print(f"hand_retarget_ros modules (not cli / launcher) importing hand_pose_estimator: {len(up)}: {', '.join(up)}")
    for name, rule in (
        ("a library -> ROS / ros / launcher / cli / hpe / gail", rule_a),
        ("b hpe / gail -> beyond the library (their nodes: and ros/)", rule_b),
        ("c CLI importers (src, bench)", rule_c),
        ("d private-name imports", rule_d),
        ("e cycles", rule_e),
        ("f function-level import problems", rule_f),
    ):
        print(f"rule {name}: {len(rule(tree))}")


if __name__ == "__main__":
    if "--report" in sys.argv[1:]:
        report()
    else:
        for problem in (rule_a, rule_b, rule_c, rule_d, rule_e, rule_f):
            for line in problem(scan()):
                print(line)
