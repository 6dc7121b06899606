"""The speed benchmark's estimators: interleaved rounds and paired (per-round) ratios."""

from __future__ import annotations

import pytest

from dmeda_ctrl.models.benchmark import _interleaved, _paired


def test_interleaved_reverses_the_order_every_other_round_and_keeps_every_round():
    calls: list[str] = []
    fns = {name: (lambda n=name: calls.append(n) or n) for name in "abc"}
    timed = _interleaved(fns, 4)
    assert calls == list("abccbaabccba")
    for name in "abc":
        t = timed[name]
        assert t.result == name
        assert len(t.rounds) == len(t.wall_rounds) == 4
        assert t.cpu == min(t.rounds) and t.wall == min(t.wall_rounds)


def test_paired_is_the_median_of_the_rounds_ratios_not_the_ratio_of_minima():
    # round 2 caught a fast moment in the denominator only: the ratio of the minima (2 / 1)
    # would be 2, the rounds' ratios are 1.5, 1.5, 10 -> median 1.5
    numerator = [3.0, 4.5, 10.0]
    denominator = [2.0, 3.0, 1.0]
    assert _paired(lambda r: numerator[r], denominator) == pytest.approx(1.5, abs=1e-15)
    assert _paired(lambda r: numerator[r] - denominator[r], denominator) == pytest.approx(0.5, abs=1e-15)


def test_track_runs_find_their_bytecode_cached_without_writing_beside_the_sources(monkeypatch):
    """The timed ``dmeda track`` processes run as in an installation (bytecode cached, in a
    temporary prefix) also under ``PYTHONDONTWRITEBYTECODE``; nothing appears in the package."""
    from pathlib import Path

    import dmeda_ctrl
    from dmeda_ctrl.models import benchmark

    package = Path(dmeda_ctrl.__file__).resolve().parent
    before = sorted(p.relative_to(package) for p in package.rglob("*"))
    seen: list[dict] = []
    run = benchmark.subprocess.run

    def spy(cmd, **kwargs):
        seen.append(dict(kwargs["env"]))
        return run(cmd, **kwargs)

    monkeypatch.setenv("PYTHONDONTWRITEBYTECODE", "1")
    monkeypatch.setattr(benchmark.subprocess, "run", spy)
    out = benchmark._track_times(0.2, repeats=2)
    assert not [k for k in out if k.endswith("_error")], out
    assert out["track_duration_s"] == 0.2 and out["track_inside_s"] > 0 and out["track_startup_wall_s"] > 0
    assert len(seen) == 5  # the untimed first run fills the cache, then 2 x (long, start-up)
    assert all("PYTHONDONTWRITEBYTECODE" not in env for env in seen)
    assert len({env["PYTHONPYCACHEPREFIX"] for env in seen}) == 1
    assert not Path(seen[0]["PYTHONPYCACHEPREFIX"]).exists()  # removed afterwards
    assert sorted(p.relative_to(package) for p in package.rglob("*")) == before
