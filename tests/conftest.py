"""Shared pytest fixtures."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import matplotlib
import pytest
from hypothesis import settings

from dmeda_ctrl import datasets as _datasets

matplotlib.use("Agg")

# CI explores the same hypothesis examples on every run (a property failure there is
# reproducible); locally each run draws new examples.
settings.register_profile("ci", derandomize=True, deadline=None)
if os.environ.get("CI"):
    settings.load_profile("ci")

REPO = Path(__file__).resolve().parents[1]


def _benchmarks_dir() -> Path | None:
    """Third-party benchmark data: ``$DMEDA_DATA/movingai``, else ``../shared/benchmarks``.

    ``dmeda_ctrl.datasets`` looks beside the checkout holding the package; an installed
    wheel (``.ci/test``, ``.ci/min-versions``) has no checkout, so the source checkout named
    by ``$DMEDA_SOURCE_ROOT`` is tried as well.  May be absent outside the dev setup.
    """
    found = _datasets.movingai_dir()
    source = os.environ.get("DMEDA_SOURCE_ROOT")
    if found is None and source:
        found = Path(source).resolve().parent / "shared" / "benchmarks" / "movingai"
    return found


SHARED_BENCHMARKS = _benchmarks_dir()
FIXTURES = Path(__file__).resolve().parent / "fixtures"
#: the robustness tests' three distributions (tests/test_analysis_robustness*.py)
ROBUSTNESS_SPECS = ["mass=normal(20,2)", "friction_theta=uniform(1.5,2.5)", "disturbance_x=scale(0.8,1.2)"]


def _register_fixture_module(name: str, path: Path) -> None:
    """Import *path* once as module *name* so test modules can ``import name``."""
    import importlib.util

    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)


#: FMUs built once per test process, shared by tests/test_fmu_*.py (``import dmeda_fmu_test_cache``).
_register_fixture_module("dmeda_fmu_test_cache", FIXTURES / "fmu" / "fmu_cache.py")
#: Tables and helpers of the streamed-CSV tests (``import dmeda_csv_test_tables``).
_register_fixture_module("dmeda_csv_test_tables", FIXTURES / "fmu" / "csv_tables.py")
#: The hostile table's files, set-ups, case types and runners (``import dmeda_hostile``).
_register_fixture_module("dmeda_hostile", FIXTURES / "hostile.py")


@pytest.fixture(scope="module")
def hostile(tmp_path_factory) -> Path:
    """Read-only hostile input files shared by the cases of tests/test_hostile_*.py (the ``{h}``
    of their tables)."""
    import dmeda_hostile  # registered above

    return dmeda_hostile.write_files(tmp_path_factory.mktemp("hostile"))


@pytest.fixture(params=["compiled", "python", "fallback"])
def writer(request, monkeypatch):
    """The writer of a streamed CSV (tests/test_fmu_csvstream.py, test_fmu_csvthreads.py): the
    compiled writer thread, a Python writer around the compiled formatter, and the fallback."""
    from dmeda_ctrl.fmu import csvstream, csvwrite

    if request.param == "fallback":
        monkeypatch.setattr(csvwrite, "_library", lambda: "switched off in the test")
    elif csvwrite.formatter_status() != "compiled":
        pytest.fail(f"the compiled CSV formatter is unavailable: {csvwrite.formatter_status()}")
    if request.param == "python":
        monkeypatch.setattr(csvstream, "_C_WRITER", False)
    return request.param


@pytest.fixture(scope="session", autouse=True)
def installed_package() -> Path:
    """The folder of the :mod:`dmeda_ctrl` under test; with ``DMEDA_TEST_INSTALLED=1`` it must
    be the installed copy in this interpreter's site-packages (``.ci/test``), not a checkout.

    Session-scoped and automatic, so every xdist worker checks its own imports.
    """
    import sysconfig

    import dmeda_ctrl
    import dmeda_ctrl.models

    package = Path(dmeda_ctrl.__file__).resolve().parent
    if os.environ.get("DMEDA_TEST_INSTALLED") == "1":
        site = {Path(sysconfig.get_paths()[k]).resolve() for k in ("purelib", "platlib")}
        for module in (dmeda_ctrl, dmeda_ctrl.models):
            where = Path(module.__file__).resolve()
            if not any(s in where.parents for s in site):
                pytest.fail(
                    f"DMEDA_TEST_INSTALLED=1 but {module.__name__} was imported from {where}, "
                    f"not from site-packages ({', '.join(map(str, sorted(site)))})",
                    pytrace=False,
                )
    return package


def run_cli(*args: str, check: bool = False, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``dmeda ARGS`` in a subprocess with the current interpreter."""
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run(
        [sys.executable, "-m", "dmeda_ctrl", *args], capture_output=True, text=True, env=env, timeout=timeout
    )
    if check and proc.returncode != 0:
        raise AssertionError(f"dmeda {' '.join(args)} failed ({proc.returncode}):\n{proc.stderr}")
    return proc


def analyse_json(capsys, *args):
    """``dmeda analyse ARGS --json`` in-process: exit 0 and exactly one line (the JSON) on stdout
    (tests/test_commands_analyse*.py)."""
    from dmeda_ctrl.cli import main

    assert main(["analyse", *args, "--json"]) == 0
    out, _err = capsys.readouterr()
    assert out.count("\n") == 1
    return out


#: 24 hex digits, as models.compiled names its libraries (tests/test_core_cache.py)
CACHE_KEY = "0123456789abcdef01234567"


@pytest.fixture
def cache_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A private cache root (``DMEDA_CACHE_DIR``)."""
    folder = tmp_path / "cache-root"
    monkeypatch.setenv("DMEDA_CACHE_DIR", str(folder))
    monkeypatch.delenv("DMEDA_CACHE_MAX_BYTES", raising=False)
    return folder


def cache_library(folder: Path, name: str, size: int, age: float) -> Path:
    """A fake compiled library of *size* bytes last used *age* seconds ago."""
    path = folder / f"{name}_{CACHE_KEY}.so"
    path.write_bytes(b"\0" * size)
    t = time.time() - age
    os.utime(path, (t, t))
    return path


#: the robot plant FMU's measured outputs (tests/test_fmu_system.py, test_fmu_stage.py, test_fmu_runner.py)
PLANT_MEAS = ("x", "y", "theta", "v", "omega")


def plant_ctrl_system(fmi=3, coupling="zoh", order="jacobi", reference="line"):
    """``(loop, System)``: the robot plant FMU (FMI *fmi*) and the native controller of *loop*."""
    import dmeda_fmu_test_cache as cache  # registered above

    from dmeda_ctrl.fmu.blocks import FMUBlock
    from dmeda_ctrl.fmu.master import controller_block
    from dmeda_ctrl.fmu.system import System, SystemOptions

    loop = cache.closed_loop(reference)
    plant = FMUBlock("plant", cache.plant_fmu(fmi))
    ctrl = controller_block(loop, "ctrl")
    conns = [(f"plant.{n}", f"ctrl.{n}") for n in PLANT_MEAS] + [
        ("ctrl.tau_r", "plant.tau_r"),
        ("ctrl.tau_l", "plant.tau_l"),
    ]
    x0 = loop.x0()
    start = {f"plant.{n}": float(v) for n, v in zip(PLANT_MEAS, x0[:5])}
    return loop, System(
        [plant, ctrl], conns, start=start, options=SystemOptions(coupling=coupling, order=order)
    )


def env_without_cache(**extra: str) -> dict[str, str]:
    """This process's environment without ``NUMBA_CACHE_DIR``/``DMEDA_CACHE_DIR``, plus *extra*
    (tests/test_core_cache.py, test_planners_numba.py)."""
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "DMEDA_CACHE_DIR")}
    env.update(extra)
    return env


def fd_jacobian(fun, x0, h=1e-6):
    """Central-difference Jacobian of *fun* (array -> array) at *x0*, step *h*."""
    import numpy as np

    x0 = np.asarray(x0, dtype=float)
    cols = []
    for i in range(x0.size):
        d = np.zeros_like(x0)
        d[i] = h
        cols.append((fun(x0 + d) - fun(x0 - d)) / (2 * h))
    return np.column_stack(cols)


def line_run(n=1001, duration=10.0, offset=None):
    """A synthetic tracking run (times, states, references): the reference on the x axis at
    1 m/s; the robot lags/offsets by a known amount (*offset(t)*, lateral)."""
    import numpy as np

    t = np.linspace(0.0, duration, n)
    refs = np.column_stack([t, 0 * t, 0 * t, 1 + 0 * t, 0 * t, 0 * t, 0 * t])
    off = np.zeros_like(t) if offset is None else offset(t)
    states = np.column_stack([t, off, 0 * t, 1 + 0 * t, 0 * t])
    return t, states, refs


def sorted_poles(p):
    """*p* as complex numbers sorted by real part, then imaginary part (to compare pole sets)."""
    import numpy as np

    p = np.asarray(p, dtype=complex)
    return p[np.lexsort((p.imag, p.real))]


@pytest.fixture
def cli():
    """The :func:`run_cli` helper as a fixture."""
    return run_cli


@pytest.fixture
def dead_pid() -> int:
    """The PID of a process that has finished."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


@pytest.fixture(scope="session")
def movingai_dir() -> Path:
    """Folder of the Moving AI benchmarks (``dmeda_ctrl.datasets.movingai_dir``).

    Absent data skips the test locally; under CI (``$CI`` set) it FAILS, so a CI run can
    never pass silently without the benchmark data.
    """
    if SHARED_BENCHMARKS is None or not SHARED_BENCHMARKS.is_dir():
        where = SHARED_BENCHMARKS if SHARED_BENCHMARKS is not None else "(no data folder)"
        message = f"Moving AI benchmarks not found at {where}; set {_datasets.DATA_ENV}"
        if os.environ.get("CI"):
            pytest.fail(message + " (CI is set: the benchmark data is required)")
        pytest.skip(message)
    return SHARED_BENCHMARKS


@pytest.fixture(scope="module")
def paper_analysis_stage(tmp_path_factory):
    """The demo's analysis stage on the paper's configuration, quick: ``(out, summary)``
    (one report serves every test of a module)."""
    import dataclasses

    import numpy as np

    from dmeda_ctrl.config import ESOGains, default_config
    from dmeda_ctrl.demo import DemoContext
    from dmeda_ctrl.demo.analysis import analysis_stage

    out = tmp_path_factory.mktemp("demo")
    config = dataclasses.replace(default_config(), eso=ESOGains.paper())
    ctx = DemoContext(out=out, config=config, seed=1, rng=np.random.default_rng(1), quick=True)
    return out, analysis_stage(ctx)
