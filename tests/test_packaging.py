"""Packaging: what the wheel and the sdist contain, that they build without warnings, that the
sdist installs and its tests collect, metadata and licence, the extras, and that
``python -m dmeda_ctrl`` runs from a source checkout whatever is installed.

The builds run on a clean copy of the checkout's files (``git ls-files``), found through
``$DMEDA_SOURCE_ROOT`` (set by ``.ci/test``) or beside these tests.
"""

from __future__ import annotations

import email
import json
import os
import re
import shutil
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

import dmeda_ctrl
from dmeda_ctrl.extras import EXTRAS

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

HERE = Path(__file__).resolve().parent
#: Folders of the checkout shipped whole in the sdist (every tracked file).
SDIST_FOLDERS = ("tests", "examples", "docs", ".ci")
SDIST_FILES = ("LICENSE", "CHANGELOG.md", "CITATION.cff", "README.md", "pyproject.toml", "MANIFEST.in")
#: Source folder -> installed package folder (pyproject's package-dir).
PACKAGE_DIRS = {"dmeda_ctrl": "dmeda_ctrl", "models": "dmeda_ctrl/models", "planners": "dmeda_ctrl/planners"}
PACKAGE_DIRS["analysis"] = "dmeda_ctrl/analysis"
_JUNK = {"__pycache__", ".venv", ".pytest_cache", ".hypothesis", "build", "dist", ".git"}


def _source_root() -> Path | None:
    env = os.environ.get("DMEDA_SOURCE_ROOT")
    candidates = [Path(env)] if env else [HERE.parent]
    for root in candidates:
        if (root / "pyproject.toml").is_file() and (root / "models" / "__init__.py").is_file():
            return root.resolve()
    return None


SOURCE = _source_root()
needs_source = pytest.mark.skipif(
    SOURCE is None and not os.environ.get("CI"), reason="no source checkout beside the tests"
)


def _require_source() -> Path:
    if SOURCE is None:  # in CI the checkout must be found (.ci/test sets DMEDA_SOURCE_ROOT)
        pytest.fail("source checkout not found: set DMEDA_SOURCE_ROOT")
    return SOURCE


def _source_files(root: Path) -> list[str]:
    """The checkout's files: git's tracked and untracked-but-not-ignored, else a filtered walk."""
    if (root / ".git").exists() and shutil.which("git"):
        out = subprocess.run(
            ["git", "-C", str(root), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            capture_output=True,
            check=True,
        )
        names = [n for n in out.stdout.decode().split("\0") if n]
        return sorted(n for n in names if (root / n).is_file())
    files = []
    for path in root.rglob("*"):
        rel = path.relative_to(root)
        junk = (
            set(rel.parts) & _JUNK or rel.parts[0].startswith(".venv") or rel.parts[0].endswith(".egg-info")
        )
        if path.is_file() and not junk and path.suffix not in (".pyc", ".so", ".fmu"):
            files.append(rel.as_posix())
    return sorted(files)


def _build_env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # else setuptools warns that it cannot byte-compile
    env.pop("PYTHONPATH", None)
    return env


def _backend(cwd: Path, call: str, out: Path) -> tuple[Path, str]:
    """Run ``setuptools.build_meta.<call>(out)`` in *cwd*; the artefact and the build log."""
    code = f"from setuptools import build_meta as b; print('ARTEFACT=' + b.{call}({str(out)!r}))"
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, env=_build_env(), timeout=600
    )
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log[-3000:]
    name = [line for line in proc.stdout.splitlines() if line.startswith("ARTEFACT=")][-1][9:]
    return out / name, log


@pytest.fixture(scope="module")
def project() -> dict:
    return tomllib.loads((_require_source() / "pyproject.toml").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """sdist from a clean copy, then the wheel from the unpacked sdist (as ``python -m build``)."""
    pytest.importorskip("setuptools", minversion="77")
    root = _require_source()
    base = tmp_path_factory.mktemp("build")
    src = base / "src"
    files = _source_files(root)
    for name in files:
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / name, src / name)
    dist = base / "dist"
    dist.mkdir()
    sdist, log_sdist = _backend(src, "build_sdist", dist)
    with tarfile.open(sdist) as tar:
        tar.extractall(base / "unpacked", filter="data")
    unpacked = base / "unpacked" / sdist.name[: -len(".tar.gz")]
    wheel, log_wheel = _backend(unpacked, "build_wheel", dist)
    return {
        "files": files,
        "sdist": sdist,
        "wheel": wheel,
        "unpacked": unpacked,
        "log": log_sdist + log_wheel,
        "base": base,
    }


def _wheel_names(wheel: Path) -> list[str]:
    with zipfile.ZipFile(wheel) as z:
        return z.namelist()


@needs_source
def test_build_has_no_warnings(built: dict) -> None:
    bad = [line for line in built["log"].splitlines() if "warn" in line.lower() or "ignored" in line.lower()]
    assert not bad, "\n".join(bad)


@needs_source
def test_wheel_holds_every_module_and_exactly_the_declared_data(built: dict, project: dict) -> None:
    names = set(_wheel_names(built["wheel"]))
    expected_py = {
        f"{PACKAGE_DIRS[f.split('/')[0]]}/{f.split('/', 1)[1]}"
        for f in built["files"]
        if f.endswith(".py") and f.split("/")[0] in PACKAGE_DIRS
    }
    assert expected_py and expected_py <= names, sorted(expected_py - names)
    declared = {
        f"{package.replace('.', '/')}/{pattern}"
        for package, patterns in project["tool"]["setuptools"]["package-data"].items()
        for pattern in patterns
    }
    assert not any(ch in "".join(declared) for ch in "*?["), "package data is declared file by file"
    data = {n for n in names if not n.endswith(".py") and ".dist-info/" not in n}
    assert data == declared
    # every tracked non-Python file inside a package folder is declared (a template or C
    # source left out of package-data breaks the installed toolbox, not the checkout)
    tracked_data = {
        f"{PACKAGE_DIRS[f.split('/')[0]]}/{f.split('/', 1)[1]}"
        for f in built["files"]
        if not f.endswith(".py") and f.split("/")[0] in PACKAGE_DIRS
    }
    assert tracked_data <= declared, sorted(tracked_data - declared)
    info = [n for n in names if ".dist-info/" in n]
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in info)
    assert not any(n.startswith(("tests/", "examples/", "docs/")) for n in names)
    # every declared data file exists in the source, in its package's folder
    mapped = project["tool"]["setuptools"]["package-dir"]
    for package, patterns in project["tool"]["setuptools"]["package-data"].items():
        top = ".".join(package.split(".")[:2])
        folder = mapped.get(top, top.replace(".", "/")) + package[len(top) :].replace(".", "/")
        for pattern in patterns:
            assert (SOURCE / folder / pattern).is_file(), (package, pattern)


@needs_source
def test_wheel_metadata(built: dict, project: dict) -> None:
    with zipfile.ZipFile(built["wheel"]) as z:
        meta = email.message_from_bytes(z.read(next(n for n in z.namelist() if n.endswith("METADATA"))))
    assert meta["Name"] == "dmeda-ctrl" and meta["Version"] == dmeda_ctrl.__version__
    assert meta["License-Expression"] == "BSD-3-Clause"
    assert meta.get_all("License-File") == ["LICENSE"]
    classifiers = set(meta.get_all("Classifier"))
    for minor in (10, 11, 12, 13):
        assert f"Programming Language :: Python :: 3.{minor}" in classifiers
    assert "Typing :: Typed" in classifiers and meta["Requires-Python"] == ">=3.10"
    extras = set(meta.get_all("Provides-Extra"))
    assert set(EXTRAS) | {"all", "test", "docs", "dev"} <= extras
    licence = (SOURCE / "LICENSE").read_text(encoding="utf-8")
    assert (
        licence.startswith("BSD 3-Clause License") and "Neither the name of the copyright holder" in licence
    )


@needs_source
def test_extras_match_the_declared_optional_dependencies(project: dict) -> None:
    optional = project["project"]["optional-dependencies"]
    core = " ".join(project["project"]["dependencies"])
    for extra, distributions in EXTRAS.items():
        declared = " ".join(optional[extra])
        for dist in distributions:
            assert dist in declared, (extra, dist)
            assert dist not in core, f"{dist} must not be a core dependency"
    assert optional["all"] == [f"dmeda-ctrl[{','.join(EXTRAS)}]"]


@needs_source
def test_sdist_is_complete(built: dict) -> None:
    with tarfile.open(built["sdist"]) as tar:
        members = {m.name.split("/", 1)[1] for m in tar.getmembers() if "/" in m.name and m.isfile()}
    wanted = {f for f in built["files"] if f.split("/")[0] in SDIST_FOLDERS} | set(SDIST_FILES)
    assert "tests/conftest.py" in wanted and any(f.startswith("tests/fixtures/") for f in wanted)
    assert wanted <= members, sorted(wanted - members)
    assert not [m for m in members if "__pycache__" in m or m.endswith((".pyc", ".so"))]


@needs_source
def test_sdist_installs_and_its_tests_collect(built: dict) -> None:
    """The wheel built from the unpacked sdist installs; the sdist's tests, copied outside it,
    collect with 0 errors against that installation."""
    base = built["base"]
    site = base / "site"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--target",
            str(site),
            str(built["wheel"]),
        ],
        capture_output=True,
        text=True,
        env=_build_env(),
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    run = base / "collect"
    for folder in ("tests", "examples"):
        shutil.copytree(built["unpacked"] / folder, run / folder)
    env = dict(_build_env(), PYTHONPATH=str(site))
    env.pop("DMEDA_TEST_INSTALLED", None)
    where = subprocess.run(
        [sys.executable, "-c", "import dmeda_ctrl.models as m; print(m.__file__)"],
        cwd=run,
        env=env,
        capture_output=True,
        text=True,
    )
    assert Path(where.stdout.strip()).is_relative_to(site), where.stderr
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider"]
        + ["-c", str(built["unpacked"] / "pyproject.toml"), "--rootdir", str(run), "tests"],
        cwd=run,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    tail = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else proc.stderr
    assert proc.returncode == 0 and "error" not in tail, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert int(tail.split()[0]) > 300, tail  # "N tests collected in ...s"


@needs_source
def test_python_m_runs_from_the_checkout_root(built: dict) -> None:
    """From a checkout root the source runs, its three top-level subpackages included."""
    src = built["base"] / "src"
    env = dict(_build_env())
    env.pop("DMEDA_TEST_INSTALLED", None)
    code = (
        "import dmeda_ctrl.analysis as a, dmeda_ctrl.models.plant as p; print(a.__file__); print(p.__file__)"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=src, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    paths = [Path(p) for p in proc.stdout.split()]
    assert paths == [src / "analysis" / "__init__.py", src / "models" / "plant.py"]
    proc = subprocess.run(
        [sys.executable, "-m", "dmeda_ctrl", "analyse", "observer", "--json"],
        cwd=src,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    poles = json.loads(proc.stdout)["poles"]  # default ESO: beta1 = 2 w, beta2 = w^2, w = 40
    assert poles == [[pytest.approx(-40.0, abs=1e-6), pytest.approx(0.0, abs=1e-6)]] * 2


def test_installed_package_under_test(installed_package: Path) -> None:
    """``.ci/test`` sets DMEDA_TEST_INSTALLED=1: then the package is the venv's copy."""
    if os.environ.get("DMEDA_TEST_INSTALLED") != "1":
        pytest.skip("not a run against the installed wheel")
    import sysconfig

    assert installed_package.is_relative_to(Path(sysconfig.get_paths()["purelib"]).resolve())
    assert (installed_package / "models" / "plant.py").is_file()
    assert (installed_package / "py.typed").is_file()


def test_optimize_and_the_bench_executors_work_without_tqdm() -> None:
    """The core install has no tqdm: 'dmeda optimize' runs (it once failed with 'tqdm is not
    installed (needed by dmeda bench)'), and an executor with progress runs without bars."""
    code = (
        "import sys; sys.modules['tqdm'] = None\n"
        "from dmeda_ctrl.cli import main\n"
        "from dmeda_ctrl.bench.runner import Task, executor\n"
        "with executor('serial', progress=True) as ex:\n"
        "    assert ex.map([Task('json:dumps', {'obj': [1]})], 'bars') == ['[1]']\n"
        "sys.exit(main(['optimize', 'sphere', '--dim', '2', '--iterations', '3', '--ants', '5', '--json']))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert json.loads(proc.stdout)["evaluations"] > 0


def test_missing_extra_on_the_command_line(tmp_path: Path) -> None:
    code = (
        "import sys; sys.modules['numba'] = None\n"
        "from dmeda_ctrl.cli import main\n"
        "sys.exit(main(['plan', sys.argv[1], '--start', '0,0', '--goal', '3,3', '--algorithm', 'astar']))\n"
    )
    grid = tmp_path / "grid.txt"
    grid.write_text("....\n....\n....\n....\n")
    proc = subprocess.run([sys.executable, "-c", code, str(grid)], capture_output=True, text=True)
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == [
        "dmeda plan: error: numba is not installed (needed by dmeda_ctrl.planners): "
        "pip install 'dmeda-ctrl[planners]'"
    ]


@needs_source
def test_citation_metadata() -> None:
    yaml = pytest.importorskip("yaml")
    cff = yaml.safe_load((_require_source() / "CITATION.cff").read_text(encoding="utf-8"))
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    assert str(cff["version"]) == dmeda_ctrl.__version__
    assert cff["license"] == "BSD-3-Clause" and cff["title"] and cff["authors"]
    changelog = (_require_source() / "CHANGELOG.md").read_text(encoding="utf-8")
    assert f"## [{dmeda_ctrl.__version__}]" in changelog


@needs_source
def test_ci_scripts_name_only_existing_test_files() -> None:
    """A renamed test module must not silently break a CI job that lists files by name."""
    import re

    assert SOURCE is not None
    for script in sorted((SOURCE / ".ci").iterdir()):
        if not script.is_file():
            continue
        for name in re.findall(r"\btests/[\w/]+\.py\b", script.read_text(encoding="utf-8")):
            assert (SOURCE / name).is_file(), f"{script.name} names {name}, which does not exist"


def _core_layer(project: dict) -> list[str]:
    contract = next(
        c for c in project["tool"]["importlinter"]["contracts"] if c.get("containers") == ["dmeda_ctrl"]
    )
    return [name.strip() for name in contract["layers"][-1].split(":")]


@needs_source
def test_the_core_layer_lists_every_core_module_and_the_readme_names_the_same(project: dict) -> None:
    """One list of the core (pyproject's layer contract): every module of ``dmeda_ctrl/`` that is
    in no other layer, no more; the README's architecture diagram names exactly these."""
    root = _require_source()
    core = _core_layer(project)
    upper = {
        name.strip()
        for layer in project["tool"]["importlinter"]["contracts"][0]["layers"][:-1]
        for name in re.split(r"[|:]", layer)
    }
    on_disk = {p.stem for p in (root / "dmeda_ctrl").glob("*.py") if p.stem != "__init__"}
    on_disk |= {p.name for p in (root / "dmeda_ctrl").iterdir() if (p / "__init__.py").is_file()}
    assert len(core) == len(set(core))
    assert set(core) == on_disk - upper
    readme = (root / "README.md").read_text(encoding="utf-8")
    diagram = readme.split("\ncore      ", 1)[1].split("```", 1)[0]
    assert sorted(re.findall(r"[A-Za-z_]+", diagram)) == sorted(core)


#: Standard-library modules newer than the oldest Python the project supports (3.10):
#: tomllib came with 3.11.
_NEWER_STDLIB = frozenset({"tomllib"})


def _guarded_by_version(node: object, parents: dict) -> bool:
    """Whether *node* sits in the body of an ``if sys.version_info >= (...)`` block."""
    import ast

    while node in parents:
        parent = parents[node]
        if (
            isinstance(parent, ast.If)
            and node in parent.body
            and "sys.version_info" in ast.unparse(parent.test)
        ):
            return True
        node = parent
    return False


def test_every_module_imports_on_the_oldest_supported_python() -> None:
    """A standard-library module newer than ``requires-python`` is imported only behind a version
    test, with its backport otherwise (``tomli`` for ``tomllib``): CI runs one Python, so an
    unguarded ``import tomllib`` (the system files' reader had one) would break ``dmeda fmu
    cosim --system`` on 3.10 unseen."""
    import ast

    import dmeda_ctrl.analysis
    import dmeda_ctrl.models
    import dmeda_ctrl.planners

    roots = {
        Path(p)
        for pkg in (dmeda_ctrl, dmeda_ctrl.models, dmeda_ctrl.planners, dmeda_ctrl.analysis)
        for p in pkg.__path__
    }
    unguarded = []
    for path in sorted(f for root in roots for f in root.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
        for node in ast.walk(tree):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            names += [node.module] if isinstance(node, ast.ImportFrom) and node.module else []
            for name in names:
                if name.split(".")[0] in _NEWER_STDLIB and not _guarded_by_version(node, parents):
                    unguarded.append(f"{path.name}:{node.lineno} imports {name}")
    assert unguarded == []
