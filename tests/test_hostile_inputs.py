"""The hostile table's inputs: limits, maps, input files, scenarios, model files and signals.

The size limits (``DMEDA_MAX_*``: samples, cells, batch, population, workers, input bytes),
maps that are too big, truncated, ragged, binary or not files at all, references and
configurations that are broken, too deeply nested, not UTF-8 or special files, scenario files
that do not fit their map, model files that call ``sys.exit`` and export options the chosen
FMU kind would ignore.  Each case must give its exit status and a one-line message, reading
no more than it needs and writing nothing.  The cases, the hostile files and the runners are
in tests/fixtures/hostile.py (``dmeda_hostile``); the outputs' and the options' tables are
tests/test_hostile_outputs.py and tests/test_hostile_options.py.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from dmeda_hostile import ApiCase, C, Case, case_counts, cli_ids, run_api_case, run_cli_case

LIMITS = [
    C("limit", "track --duration 1e7", 2, "limit of 5e+07 (set DMEDA_MAX_SAMPLES"),
    C("limit", "track --dt 1e-7", 2, "needs 3e+08 samples"),
    C("limit", "track --reference {h}/span.json", 2, "the reference's 1e+08 s"),
    C("limit", "track --duration 100", 2, "DMEDA_MAX_SAMPLES", env={"DMEDA_MAX_SAMPLES": "1000"}),
    C(
        "limit",
        "track --duration 10",
        2,
        "DMEDA_MAX_SAMPLES must be a number",
        env={"DMEDA_MAX_SAMPLES": "lots"},
    ),
    C("limit", "analyse observer --sweep-bandwidth 1:300:100000000", 2, "DMEDA_MAX_BATCH"),
    C("limit", "optimize sphere --ants 100000000", 2, "DMEDA_MAX_POPULATION"),
    C("limit", "optimize sphere --ants 1e8", 2, "DMEDA_MAX_POPULATION"),
    C("limit", "optimize sphere --dim 1e8", 2, "--dim 100000000 needs 1e+08"),
    C("limit", "optimize sphere --dim 100000 --ants 50", 2, "--ants 50 in --dim 100000"),
    C("limit", "optimize sphere --iterations 1e9", 2, "DMEDA_MAX_BATCH"),
    C("limit", "bench table1 --runs 1e9 --out o", 2, "DMEDA_MAX_BATCH"),
    C("limit", "bench table1 --workers 100000 --out o", 2, "DMEDA_MAX_WORKERS"),
    # checked before the closed loop is built and before any worker is forked
    C(
        "limit",
        "sweep mass=normal(20,2) --runs 4 --executor process --workers 100000 --out o",
        2,
        "--workers 100000 needs 1e+05 workers, more than the limit of 64 (set DMEDA_MAX_WORKERS",
    ),
    C("limit", "sweep mass=normal(20,2) --executor thread --workers 65 --out o", 2, "DMEDA_MAX_WORKERS"),
    C("limit", "sweep mass=normal(20,2) --threads 100000 --out o", 2, "--threads 100000 needs"),
]

MAPS = [
    C("map", "plan {h}/huge_header.png --start 1,1 --goal 2,2", 2, "(20000 x 20000 cells) needs 4e+08 cells"),
    C("map", "plan {h}/big_header.png --start 1,1 --goal 2,2", 2, "10000 x 10000 cells) needs 1e+08 cells"),
    C(
        "map",
        "plan {h}/small.png --start 1,1 --goal 2,2",
        2,
        "DMEDA_MAX_CELLS",
        env={"DMEDA_MAX_CELLS": "10"},
    ),
    C("map", "plan {h}/truncated.png --start 1,1 --goal 2,2", 2, "cannot decode the image"),
    C("map", "plan {h}/huge.map --start 1,1 --goal 2,2", 2, "100000 x 100000 cells"),
    C("map", "plan {h}/huge.npy --start 1,1 --goal 2,2", 2, "DMEDA_MAX_CELLS"),
    C("map", "plan {h}/vector.npy --start 1,1 --goal 2,2", 2, "must be 2-D or 3-D"),
    C("map", "plan {h}/objects.npy --start 1,1 --goal 2,2", 2, "numbers or booleans"),
    C("map", "plan {h}/garbage.npy --start 1,1 --goal 2,2", 2, "not a plain .npy array"),
    C("map", "plan {h}/ragged.map --start 1,1 --goal 2,2", 2, "ragged"),
    C("map", "plan {h}/badchar.map --start 1,1 --goal 2,2", 2, "unknown map character"),
    C("map", "plan {h}/noheader.map --start 1,1 --goal 2,2", 2, "header lacks 'width'"),
    C("map", "plan {h}/binary.map --start 1,1 --goal 2,2", 2, "not UTF-8"),
    C("map", "plan {h}/fifo --start 1,1 --goal 2,2", 2, "not a regular file"),
    C("map", "plan /dev/zero --start 1,1 --goal 2,2", 2, "not a regular file"),
    C("map", "plan {h}/folder --start 1,1 --goal 2,2", 2, "directory"),
    C("map", "plan {h}/missing.map --start 1,1 --goal 2,2", 2, "not found"),
    C("map", "plan {h}/bom.map --start 1,1 --goal 20,20", 0, "length"),
    C("map", "plan {h}/lak105d.map --scen {h}/bom.scen --json", 0, '"solved": 1'),
    C("map", "plan {h}/" + "m" * 300 + ".map --start 1,1 --goal 2,2", 2, "File name too long"),
    C(
        "map",
        "plan {h}/lak105d.map --start 1,1 --goal 2,2",
        2,
        "DMEDA_MAX_INPUT_BYTES",
        env={"DMEDA_MAX_INPUT_BYTES": "100"},
    ),
]

FILES = [
    C("input file", "track --reference {h}/deep.json", 2, "is not valid JSON: nested too deeply"),
    C("input file", "track --reference {h}/broken.json", 2, "is not valid JSON"),
    C("input file", "track --reference {h}/latin1.json", 2, "not UTF-8"),
    C("input file", "track --reference {h}/fifo", 2, "not a regular file"),
    C("input file", "track --reference /dev/zero", 2, "not a regular file"),
    C("input file", "track --reference {h}/missing.json", 2, "does not exist"),
    C("input file", "track --reference squre", 2, "unknown reference 'squre'"),
    C("input file", "track --config {h}/binary.toml", 2, "binary.toml' is not UTF-8"),
    C("input file", "track --config {h}/deep.toml", 2, "deep.toml: invalid TOML"),
    C("input file", "track --config {h}/bad.toml", 2, "bad.toml: invalid TOML"),
    C("input file", "track --config {h}/fifo", 2, "not a regular file"),
    C("input file", "track --config {h}/folder", 2, "is a folder"),
    C("input file", "track --config {h}/missing.toml", 2, "not found"),
    C("input file", "analyse loop --config {h}/binary.toml", 2, "binary.toml"),
    C("input file", "demo --config {h}/unknown.toml --stages config --out o", 2, "did you mean 'mass'"),
    C(
        "input file",
        "plan {h}/lak105d.map --start 1,1 --goal 2,2 -o n_ants=" + "[" * 5000 + "]" * 5000,
        2,
        "nested too deeply",
    ),
]

MODEL_EXPORT = [
    # sys.exit() in a model file is a failed model file (it ended the run with exit 0, no FMU)
    C(
        "model export",
        "fmu export --model {h}/exits.py:f --out x.fmu",
        2,
        "exits.py: running the file failed: it called sys.exit(0)",
    ),
    C(
        "model export",
        "fmu export --model {h}/exits_in_func.py:f --out x.fmu",
        2,
        "f() failed: it called sys.exit(3)",
    ),
    # options the chosen kind would ignore are refused
    C(
        "model export",
        "fmu export --kind controller --disturbance square --out x.fmu",
        2,
        "--disturbance applies to --kind closed-loop",
    ),
    C(
        "model export",
        "fmu export --kind plant --disturbance none --out x.fmu",
        2,
        "--disturbance applies to --kind closed-loop",
    ),
    C(
        "model export",
        "fmu export --kind plant --reference line --out x.fmu",
        2,
        "--reference applies to --kind closed-loop or controller",
    ),
    C(
        "model export",
        "fmu export --model {h}/exits.py:f --kind plant --out x.fmu",
        2,
        "exits.py: running the file failed: it called sys.exit(0)",
    ),
]

SIGNALS = [
    C("signal", "track --delay-signal command", 2, "--delay-signal needs --delay SECONDS > 0"),
    C("signal", "track --delay-signal torque --delay 0", 2, "--delay-signal needs --delay"),
]

SCENARIOS = [
    C(
        "scenario",
        "plan {h}/lak105d.map --scen {h}/other_map.scen",
        2,
        "line 3: the line is for map 'maze512-1-0.map'",
    ),
    C(
        "scenario",
        "plan {h}/lak105d.map --scen {h}/negative_opt.scen",
        2,
        "line 3: optimal length must be finite and >= 0",
    ),
    C("scenario", "plan {h}/lak105d.map --scen {h}/nan_opt.scen", 2, "line 2: optimal length"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/inf_opt.scen", 2, "line 2: optimal length"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/outside.scen", 2, "goal (31, 20) lies outside"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/size.scen", 2, "for a 512 x 512 map, the map is 31 x 25"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/fields.scen", 2, "expected 9 fields"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/text.scen", 2, "non-numeric field"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/version.scen", 2, "unsupported scenario version"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/empty.scen", 2, "has no problems"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/fifo", 2, "not a regular file"),
    C("scenario", "plan {h}/lak105d.map --scen {h}/lak105d.map", 2, "expected 9 fields"),
]

CLI_CASES: list[Case] = LIMITS + MAPS + FILES + MODEL_EXPORT + SIGNALS + SCENARIOS


@pytest.mark.parametrize("case", CLI_CASES, ids=cli_ids(CLI_CASES))
def test_cli_case(case, hostile, tmp_path, monkeypatch, capsys):
    run_cli_case(case, hostile, tmp_path, monkeypatch, capsys)


# --------------------------------------------------------------------------- API cases
def _api_cases() -> list[ApiCase]:
    from dmeda_ctrl.analysis.observer import parse_sweep_range
    from dmeda_ctrl.config import load_config
    from dmeda_ctrl.errors import ConfigError, LimitError, MapError, ReferenceFileError
    from dmeda_ctrl.io import read_json_file
    from dmeda_ctrl.limits import check_limit
    from dmeda_ctrl.optim import optimizer, problem
    from dmeda_ctrl.planners.mapio import load_map, read_scenario
    from dmeda_ctrl.reference_table import ReferenceTable

    def minimize_big(h: Path, t: Path) -> Any:
        return optimizer("de-mmaco", {"ants": 10**7, "archive": 10}).minimize(problem("sphere", 10), 100)

    def nested_pso(h: Path, t: Path) -> Any:
        return optimizer("pso-ga", {"pso": {"particles": 10**7}}).minimize(problem("sphere", 10), 100)

    return [
        ApiCase(
            "limit",
            "check_limit nan",
            lambda h, t: check_limit("samples", float("nan"), "x"),
            LimitError,
            "DMEDA_MAX_SAMPLES",
        ),
        ApiCase(
            "limit",
            "check_limit inf",
            lambda h, t: check_limit("cells", float("inf"), "x"),
            LimitError,
            "DMEDA_MAX_CELLS",
        ),
        ApiCase(
            "limit",
            "problem dim 1e8",
            lambda h, t: problem("sphere", 10**8),
            LimitError,
            "DMEDA_MAX_POPULATION",
        ),
        ApiCase("limit", "minimize 1e7 ants", minimize_big, LimitError, "de-mmaco with 10000000 individuals"),
        ApiCase("limit", "minimize nested pso", nested_pso, LimitError, "DMEDA_MAX_POPULATION"),
        ApiCase(
            "limit",
            "sweep 1e8",
            lambda h, t: parse_sweep_range("1:300:100000000"),
            LimitError,
            "DMEDA_MAX_BATCH",
        ),
        ApiCase("map", "load_map fifo", lambda h, t: load_map(h / "fifo"), MapError, "not a regular file"),
        ApiCase(
            "map",
            "load_map png bomb",
            lambda h, t: load_map(h / "huge_header.png"),
            LimitError,
            "DMEDA_MAX_CELLS",
        ),
        ApiCase(
            "map", "load_map npy header", lambda h, t: load_map(h / "huge.npy"), LimitError, "DMEDA_MAX_CELLS"
        ),
        ApiCase(
            "scenario",
            "read_scenario other map",
            lambda h, t: read_scenario(h / "other_map.scen", map_name="lak105d.map"),
            MapError,
            "line 3",
        ),
        ApiCase(
            "scenario",
            "read_scenario negative",
            lambda h, t: read_scenario(h / "negative_opt.scen"),
            MapError,
            "line 3: optimal length",
        ),
        ApiCase(
            "scenario",
            "read_scenario shape",
            lambda h, t: read_scenario(h / "size.scen", shape=(25, 31)),
            MapError,
            "512 x 512",
        ),
        ApiCase(
            "input file",
            "reference deep JSON",
            lambda h, t: ReferenceTable.load(h / "deep.json"),
            ReferenceFileError,
            "nested too deeply",
        ),
        ApiCase(
            "input file",
            "read_json_file deep",
            lambda h, t: read_json_file(h / "deep.json"),
            ConfigError,
            "nested too deeply",
        ),
        ApiCase(
            "input file",
            "load_config binary",
            lambda h, t: load_config(h / "binary.toml"),
            ConfigError,
            "binary.toml' is not UTF-8",
        ),
        ApiCase(
            "input file",
            "load_config deep",
            lambda h, t: load_config(h / "deep.toml"),
            ConfigError,
            "invalid TOML",
        ),
        ApiCase(
            "input file",
            "load_config fifo",
            lambda h, t: load_config(h / "fifo"),
            ConfigError,
            "not a regular file",
        ),
    ]


API_CASES = _api_cases()


@pytest.mark.parametrize("case", API_CASES, ids=[c.name for c in API_CASES])
def test_api_case(case, hostile, tmp_path, monkeypatch):
    run_api_case(case, hostile, tmp_path, monkeypatch)


def test_table_covers_every_class():
    counts = case_counts(CLI_CASES, API_CASES)
    for cls in ("limit", "map", "input file", "scenario", "model export"):
        assert counts.get(cls, 0) >= 5, counts
