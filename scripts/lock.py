"""Write requirements.lock: the exact installed version of every distribution the requirement files pull in.

Run with the interpreter of the environment the tests passed in (``make lock`` uses ``.venv/bin/python``)::

    python scripts/lock.py -o requirements.lock requirements.txt requirements-ros.txt requirements-test.txt ...

The closure is walked over the installed distributions' metadata (``Requires-Dist``, with the requested extras
and this interpreter's environment markers), so nothing is downloaded and the result is what is installed now,
not what an index would resolve today. Local version labels are dropped (``torch 2.13.0+cpu`` is pinned as
``torch==2.13.0``, which both the CPU build and PyPI's build satisfy). The output is a pip constraints file
(``pip install -c requirements.lock -r requirements.txt``): no extras, no editable lines.
"""

from __future__ import annotations

import argparse
import platform
import re
import sys
from importlib.metadata import PackageNotFoundError, distribution
from pathlib import Path

from packaging.requirements import InvalidRequirement, Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version


def read_requirements(path: Path) -> list[Requirement]:
    """The requirements of one file: comments, blank lines and pip options (``-r``, ``--index-url``) skipped."""
    reqs = []
    for n, raw in enumerate(path.read_text().splitlines(), 1):
        line = re.sub(r"(^|\s)#.*$", "", raw).strip()
        if not line or line.startswith("-"):
            continue
        try:
            reqs.append(Requirement(line))
        except InvalidRequirement as e:
            raise SystemExit(f"error: {path}:{n}: {e}") from None
    return reqs


def closure(roots: list[Requirement]) -> dict[str, str]:
    """canonical name -> installed version (local label dropped) of the roots and everything they require."""
    pins: dict[str, str] = {}
    seen: set[tuple[str, frozenset[str]]] = set()
    todo = [r for r in roots if r.marker is None or r.marker.evaluate()]
    while todo:
        req = todo.pop()
        name = canonicalize_name(req.name)
        key = (name, frozenset(req.extras))
        if key in seen:
            continue
        seen.add(key)
        try:
            dist = distribution(req.name)
        except PackageNotFoundError:
            raise SystemExit(f"error: {req.name} (required as {req}) is not installed in {sys.prefix}") from None
        version = Version(dist.version)
        if req.specifier and not req.specifier.contains(version, prereleases=True):
            raise SystemExit(f"error: installed {dist.metadata['Name']} {version} does not satisfy {req}")
        pins[name] = version.public
        for dep in dist.requires or []:
            sub = Requirement(dep)
            envs = [{"extra": e} for e in req.extras] or [{"extra": ""}]
            if sub.marker is None or any(sub.marker.evaluate(env) for env in envs):
                sub.marker = None
                todo.append(sub)
    return pins


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, walk the closure, write the lock file."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("requirements", nargs="+", type=Path, help="requirement files whose closure is pinned")
    parser.add_argument("-o", "--output", type=Path, required=True, help="the constraints file to write")
    args = parser.parse_args(argv)
    for path in args.requirements:
        if not path.is_file():
            parser.error(f"no such requirements file: {path}")
    roots = [r for path in args.requirements for r in read_requirements(path)]
    pins = closure(roots)
    py = platform.python_version()
    header = [
        "# Exact versions the test suite passed with: a pip constraints file, written by `make lock`",
        "# (scripts/lock.py) from the installed closure of " + ", ".join(p.name for p in args.requirements) + ".",
        f"# Python {py} on {platform.system()} {platform.machine()}; environment markers were evaluated there.",
        "# Used as `pip install -c requirements.lock -r requirements.txt ...` by `make venv` (demo, test).",
    ]
    body = [f"{name}=={pins[name]}" for name in sorted(pins)]
    args.output.write_text("\n".join(header + body) + "\n")
    print(f"{args.output}: {len(body)} pins")
    return 0


if __name__ == "__main__":
    sys.exit(main())
