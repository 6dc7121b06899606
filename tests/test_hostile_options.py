"""The hostile table's options: bad values and bad combinations of the commands' options.

Seeds, coordinates, durations, steps, gains, ranges and choices a command must refuse, option
combinations that do not go together, sweep distributions that leave a parameter's physical
range, and every numeric option of every command given ``nan``, ``inf``, a negative number,
zero, a fraction or text where it cannot take it (the message names the option).  The cases,
the hostile files and the runner are in tests/fixtures/hostile.py (``dmeda_hostile``); the
inputs' and the outputs' tables are tests/test_hostile_inputs.py and
tests/test_hostile_outputs.py.
"""

from __future__ import annotations

import pytest
from dmeda_hostile import LAK, C, Case, case_counts, cli_ids, run_cli_case

from dmeda_ctrl.cli import main

OPTIONS = [
    C(
        "option",
        "plan {h}/lak105d.map --start 1,1 --goal 2,2 --seed -1",
        2,
        "argument --seed: expected non-negative integer, got '-1'",
    ),
    C("option", "track --seed -1", 2, "argument --seed: expected non-negative integer"),
    C("option", "optimize sphere --seed -1", 2, "argument --seed: expected non-negative integer"),
    C("option", "demo --out o --seed -1", 2, "argument --seed: expected non-negative integer"),
    C("option", "bench table1 --out o --seed -2", 2, "argument --seed: expected non-negative integer"),
    C("option", "track --seed abc", 2, "argument --seed: expected non-negative integer, got 'abc'"),
    C("option", "track --seed 1.5", 2, "argument --seed: expected non-negative integer"),
    C("option", "plan {h}/lak105d.map --start -1,0 --goal 2,2", 2, "start"),
    C("option", "plan {h}/lak105d.map --start 1 --goal 2,2", 2, "start must be X,Y or X,Y,Z"),
    C("option", "plan {h}/lak105d.map --start a,b --goal 2,2", 2, "start must be integers"),
    C("option", "plan {h}/lak105d.map --start 1,1,1 --goal 2,2", 2, "different dimensions"),
    C(
        "option",
        "plan {h}/lak105d.map --start 1,1 --goal 2,2 --inflate -2",
        2,
        "argument --inflate: expected finite number >= 0",
    ),
    C("option", "plan {h}/lak105d.map --start 1,1 --goal 2,2 --inflate nan", 2, "argument --inflate"),
    C("option", "plan {h}/lak105d.map --start 0,0 --goal 0,0 --trajectory t.json", 2, "no trajectory"),
    C(
        "option",
        "plan {h}/lak105d.map --start 1,1 --goal 2,2 --cell-size 0",
        2,
        "argument --cell-size: expected finite number > 0",
    ),
    C("option", "plan {h}/lak105d.map --start 1,1 --goal 2,2 --v-max -1", 2, "argument --v-max"),
    C(
        "option",
        "plan {h}/lak105d.map --start 1,1 --goal 2,2 --max-iterations 0",
        2,
        "argument --max-iterations: expected positive integer",
    ),
    C(
        "option",
        "plan {h}/lak105d.map --scen {h}/empty.scen --limit 0",
        2,
        "argument --limit: expected positive integer",
    ),
    C("option", "plan {h}/lak105d.map --start 1,1 --goal 2,2 --limit 3", 2, "--limit applies to --scen"),
    C(
        "option",
        "plan {h}/lak105d.map --scen {h}/empty.scen --start 1,1",
        2,
        "either --scen or --start/--goal",
    ),
    C("option", "plan {h}/lak105d.map --scen {h}/empty.scen --plot p.png", 2, "single query"),
    C("option", "plan {h}/lak105d.map --start 1,1", 2, "--start and --goal are required"),
    C("option", "plan {h}/lak105d.map --start 1,1 --goal 2,2 -o n_ants", 2, "KEY=VALUE"),
    C("option", "plan {h}/lak105d.map --start 1,1 --goal 2,2 -o nants=3", 2, "did you mean"),
    C(
        "option",
        "plan {h}/lak105d.map --start 1,1 --goal 2,2 -a astar --heuristic goal",
        2,
        "--heuristic applies",
    ),
    C("option", "plan {h}/lak105d.map --start 1,1 --goal 2,2 -a dijkstra", 2, "invalid choice"),
    C("option", "track --dt 0", 2, "--dt must be > 0"),
    C("option", "track --dt -1", 2, "--dt must be > 0"),
    C("option", "track --dt nan", 2, "--dt must be finite"),
    C("option", "track --duration inf", 2, "--duration must be finite"),
    C("option", "track --duration -3", 2, "--duration must be > 0"),
    C("option", "track --duration 2 --dt 2", 2, "--dt 2 s must be smaller than the simulated time"),
    C("option", "track --duration 1 --delay 1.5", 2, "--delay 1.5 s must be smaller"),
    C("option", "track --noise -0.1", 2, "--noise must be >= 0"),
    C("option", "track --eso-beta1 10", 2, "must be given together"),
    C("option", "track --eso-bandwidth 10 --eso-beta1 1 --eso-beta2 1", 2, "not both"),
    C("option", "track --noise 0.1 --method cvodes", 2, "--noise needs --method rk4"),
    C("option", "track --torque-limit 0", 2, "--torque-limit must be > 0"),
    C("option", "track --method midpoint", 2, "invalid choice"),
    C("option", "track --method euler", 2, "--method euler discretises the controller: it needs --period T"),
    C("option", "track --period 0.01 --dt 3e-3", 2, "--dt 0.003 s must divide --period 0.01 s"),
    C("option", "analyse loop --v-ref nan", 2, "argument --v-ref: expected finite number"),
    C("option", "analyse observer --beta1 -1 --beta2 1", 2, "argument --beta1: expected finite number > 0"),
    C("option", "analyse observer --sweep-bandwidth 1:300", 2, "LO:HI:N"),
    C("option", "analyse observer --sweep-bandwidth 300:1:5", 2, "LO > HI"),
    C("option", "analyse observer --sweep-bandwidth 1:300:5 --beta1 1", 2, "cannot be combined"),
    C("option", "analyse kinematic --kx 0", 2, "argument --kx: expected finite number > 0"),
    C("option", "optimize sphere --dim 0", 2, "argument --dim: expected positive integer"),
    C("option", "optimize sphere --ants -5", 2, "argument --ants: expected positive integer"),
    C("option", "optimize sphre", 2, "did you mean 'sphere'"),
    C("option", "optimize sphere --algorithm antz --dim 2", 2, "unknown optimizer"),
    C("option", "optimize rosenbrock --dim 1", 2, "rosenbrock needs dim >= 2"),
    C("option", "bench table1 --runs 1 --out o", 2, "--runs must be >= 2"),
    C("option", "sweep mass=uniform(15,25) --sampling sobol --runs 10 --out o", 2, "needs a power of 2 runs"),
    C("option", "bench table1 --workers 0 --out o", 2, "argument --workers: expected positive integer"),
    C("option", "bench table1 --executor dask --out o", 2, "needs --scheduler"),
    C("option", "bench table1 --scheduler tcp://x:1 --out o", 2, "needs --executor dask"),
    C("option", "bench table3 --out o", 2, "invalid choice"),
    C("option", "bench table1", 2, "--out"),
    C("option", "demo --out o --stages confg", 2, "unknown demo stage 'confg'"),
    C("option", "report --out o --eso best", 2, "invalid choice"),
    C("option", "frobnicate", 2, "invalid choice"),
    C("option", "", 2, "required"),
    C("option", "track --unknown-option 1", 2, "unrecognized arguments"),
]

# a parameter distribution must stay within the parameter's physical bounds (no impossible
# sample simulated and counted as "diverged"); a truncation is explicit
SWEEPS = [
    C("sweep", "sweep mass=uniform(-30,-10) --out o", 2, "[-30, -10], outside the physical range of mass"),
    C("sweep", "sweep inertia=uniform(-1,-0.5) --out o", 2, "outside the physical range of inertia, [1e-09"),
    C("sweep", "sweep mass=normal(20,100) --out o", 2, "use truncnormal(20,100) to truncate it there"),
    C("sweep", "sweep mass=normal(20,3) --out o", 2, "reaches [-1.1, 41.1] (mean ± 7.03 std)"),
    C("sweep", "sweep mass=truncnormal(-20,1) --out o", 2, "keeps 2.8e-89 of the normal's probability"),
    C("sweep", "sweep friction_theta=scale(-1,1) --out o", 2, "outside the physical range of friction_theta"),
    C("sweep", "sweep kx=uniform(0,5) --out o", 2, "outside the physical range of kx"),
    C("sweep", "sweep mass=truncnormal(20,2,-5,30) --out o", 2, "the truncation leaves the physical range"),
    C("sweep", "sweep mass=truncnormal(20,2,5) --out o", 2, "truncnormal takes 2 or 4 arguments"),
    C("sweep", "sweep mass=uniform(10,30,40) --out o", 2, "uniform takes 2 arguments"),
    # a --model loop: its own parameter names and bounds, the robot's options refused
    C("sweep", "sweep --model cartpole mass=normal(20,2) --out o", 2, "unknown parameter 'mass'"),
    C("sweep", "sweep --model cartpole b_x=uniform(-1,1) --out o", 2, "outside the physical range of b_x"),
    C("sweep", "sweep --model cartpole M=uniform(1,2) --torque-limit 5 --out o", 2, "an option of the robot"),
    C(
        "sweep",
        "sweep --model cartpole M=uniform(1,2) --setpoint inf --out o",
        2,
        "--setpoint must be finite",
    ),
]

# every numeric option of every command, with values it must refuse (message names the option)
_PLAN = "plan {h}/lak105d.map --start 1,1 --goal 2,2"
_NUMERIC: list[tuple[str, str, tuple[str, ...]]] = [
    ("track", "--duration", ("nan", "inf", "-inf", "0", "-1", "abc")),
    ("track", "--dt", ("nan", "inf", "-inf", "0", "-1e-3", "abc")),
    ("track", "--noise", ("nan", "inf", "-1", "abc")),
    ("track", "--delay", ("nan", "inf", "-0.1", "abc")),
    ("track", "--torque-limit", ("nan", "inf", "0", "-5", "abc")),
    ("track", "--eso-bandwidth", ("nan", "inf", "0", "-5", "abc")),
    ("track", "--initial-offset", ("nan", "inf", "-inf", "abc")),
    ("track", "--seed", ("-1", "1.5", "abc", "nan", "1e400")),
    (_PLAN, "--inflate", ("nan", "inf", "-2", "abc")),
    (_PLAN, "--cell-size", ("nan", "inf", "0", "-1", "abc")),
    (_PLAN, "--v-max", ("nan", "inf", "0", "-1")),
    (_PLAN, "--a-max", ("nan", "inf", "0", "-1")),
    (_PLAN, "--omega-max", ("nan", "inf", "0", "-1")),
    (_PLAN, "--seed", ("-1", "1.5", "abc", "1e400")),
    (_PLAN, "--max-iterations", ("0", "-3", "1.5", "abc")),
    (_PLAN, "--max-walks", ("0", "-3", "1.5", "abc")),  # was "termination max_evaluations must be ..."
    ("analyse observer", "--beta1", ("nan", "inf", "0", "-1", "abc")),
    ("analyse observer", "--bandwidth", ("nan", "inf", "0", "-1", "abc")),
    ("analyse observer", "--alpha", ("nan", "0", "-1", "abc")),
    ("analyse observer", "--delta", ("nan", "0", "-1", "abc")),
    ("analyse observer", "--sample-time", ("nan", "inf", "0", "-1")),
    ("analyse observer", "--duration", ("nan", "inf", "0", "-1")),
    ("analyse loop", "--v-ref", ("nan", "inf", "-inf", "abc")),
    ("analyse loop", "--omega-ref", ("nan", "inf", "abc")),
    ("analyse loop", "--eso-bandwidth", ("nan", "0", "-1", "abc")),
    ("analyse kinematic", "--v-ref", ("nan", "inf", "abc")),
    ("analyse kinematic", "--ky", ("nan", "0", "-1", "abc")),
    ("analyse kinematic", "--ktheta", ("nan", "0", "-1", "abc")),
    ("optimize sphere", "--dim", ("0", "-1", "1.5", "abc", "nan")),
    ("optimize sphere", "--iterations", ("0", "-1", "1.5", "abc")),
    ("optimize sphere", "--ants", ("0", "-1", "1.5", "abc")),
    ("optimize sphere", "--seed", ("-1", "1.5", "abc")),
    ("demo --out o", "--seed", ("-1", "1.5", "abc")),
    ("bench table1 --out o", "--seed", ("-1", "abc")),
    ("bench table1 --out o", "--runs", ("0", "-1", "1.5", "abc")),
    ("bench table1 --out o", "--workers", ("0", "-1", "abc")),
    ("fmu cosim x.fmu", "--me-step", ("0", "-1e-3", "nan", "inf", "abc")),
    ("fmu cosim x.fmu", "--tolerance", ("0", "-1", "nan", "abc")),
    ("fmu cosim x.fmu", "--timeout", ("-1", "nan", "abc")),
    ("fmu simulate x.fmu", "--tolerance", ("0", "-1", "nan")),
]
NUMERIC = [
    Case("numeric option", (*prefix.split(), option, value), 2, option)
    for prefix, option, values in _NUMERIC
    for value in values
]

CLI_CASES: list[Case] = OPTIONS + NUMERIC + SWEEPS


@pytest.mark.parametrize("case", CLI_CASES, ids=cli_ids(CLI_CASES))
def test_cli_case(case, hostile, tmp_path, monkeypatch, capsys):
    run_cli_case(case, hostile, tmp_path, monkeypatch, capsys)


def test_negative_start_is_a_value_not_an_option(tmp_path, capsys):
    code = main(["plan", str(LAK), "--start", "-1,0", "--goal", "2,2"])
    err = capsys.readouterr().err
    assert code == 2 and "expected one argument" not in err and "start (-1,0) is outside" in err


def test_table_covers_every_class():
    counts = case_counts(CLI_CASES)
    for cls in ("option", "numeric option"):
        assert counts.get(cls, 0) >= 5, counts
