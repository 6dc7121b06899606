"""``dmeda optimize``: JSON shape, equal budgets, error exits."""

from __future__ import annotations

import json

import pytest

from dmeda_ctrl.cli import main


def test_json_shape_and_budget(cli):
    proc = cli(
        "optimize", "schwefel12", "--dim", "5", "--iterations", "20", "--ants", "10", "--json", "--seed", "2"
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert {"best", "evaluations", "history", "x_best", "algorithm", "time_s"} <= set(out)
    assert out["evaluations"] == 200 and out["algorithm"] == "de-mmaco"
    assert len(out["x_best"]) == 5
    assert len(out["history"]) == 20
    assert out["history"][-1]["evaluations"] == 200 and out["history"][-1]["best"] == out["best"]
    assert all(-100 <= v <= 100 for v in out["x_best"])


@pytest.mark.parametrize("algo", ["acor", "iaco", "pso", "ga", "pso-ga", "scipy-de", "cma-es"])
def test_every_algorithm_same_budget(cli, algo):
    proc = cli(
        "optimize", "quartic", "--dim", "3", "--iterations", "7", "--ants", "6", "--algorithm", algo, "--json"
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["evaluations"] == 42
    assert out["best"] >= out["best_true"]


def test_text_output(cli):
    proc = cli("optimize", "sphere", "--dim", "2", "--iterations", "5", "--ants", "4")
    assert proc.returncode == 0 and "best" in proc.stdout and "20 evaluations" in proc.stdout


@pytest.mark.parametrize(
    "args, message",
    [
        (["schwefel", "--dim", "3"], "did you mean 'schwefel12'"),
        (["sphere", "--dim", "0"], "argument --dim: expected positive integer, got '0'"),
        (["sphere", "--iterations", "0"], "argument --iterations: expected positive integer"),
        (["sphere", "--ants", "-2"], "argument --ants: expected positive integer, got '-2'"),
        (["sphere", "--algorithm", "cmaes2"], "unknown optimizer"),
        (["sphere", "--dim", "x"], "argument --dim: expected positive integer, got 'x'"),
        (["sphere", "--ants", "100000000"], "DMEDA_MAX_POPULATION"),
    ],
)
def test_bad_input_exit_2_one_line(args, message, capsys):
    assert main(["optimize", *args]) == 2
    out, err = capsys.readouterr()
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert out == ""
