"""Print a pip constraints file pinning every runtime dependency to its declared minimum.

Usage: ``python .ci/constraints.py [pyproject.toml] [extra ...]`` (default extras: the
runtime extras planners, bench, dask).  Every requirement of ``[project] dependencies``
and of the named extras must have a ``>=`` lower bound (the script fails otherwise);
requirements whose environment marker does not hold here are left out.  Self-references
(``dmeda-ctrl[...]``) are followed.  Needs ``packaging`` (pip's dependency, installed by
.ci/min-versions).
"""

from __future__ import annotations

import sys
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

RUNTIME_EXTRAS = ("planners", "bench", "dask")


def minimum_pins(pyproject: Path, extras: tuple[str, ...]) -> dict[str, str]:
    project = tomllib.loads(pyproject.read_text(encoding="utf-8"))["project"]
    own = canonicalize_name(project["name"])
    optional = project.get("optional-dependencies", {})
    pending = list(project["dependencies"])
    seen_extras: set[str] = set()
    for extra in extras:
        pending += optional[extra]
        seen_extras.add(extra)
    pins: dict[str, str] = {}
    while pending:
        req = Requirement(pending.pop(0))
        if req.marker is not None and not req.marker.evaluate({"extra": ""}):
            continue
        name = canonicalize_name(req.name)
        if name == own:
            for extra in sorted(req.extras - seen_extras):
                pending += optional[extra]
                seen_extras.add(extra)
            continue
        lower = [s.version for s in req.specifier if s.operator == ">="]
        if len(lower) != 1:
            raise SystemExit(f"{pyproject}: runtime dependency {req} has no single '>=' lower bound")
        pins[name] = lower[0]
    return pins


def main(argv: list[str]) -> int:
    pyproject = Path(argv[0]) if argv else Path(__file__).resolve().parents[1] / "pyproject.toml"
    extras = tuple(argv[1:]) or RUNTIME_EXTRAS
    for name, version in sorted(minimum_pins(pyproject, extras).items()):
        print(f"{name}=={version}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
