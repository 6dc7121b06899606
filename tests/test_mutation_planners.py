"""Tests written from mutation testing of the planners (``.ci/mutation planners/...``).

A* is checked by the textbook properties of best-first search with a consistent heuristic,
computed independently of the planner: scipy's Dijkstra on a graph built cell by cell
(:func:`test_planners_astar.independent_adjacency`) gives the exact distance from the start,
the octile distance is computed here from its definition (sorted coordinate differences),
and then A* must expand every cell with ``g + h < C*`` and no cell with ``g + h > C*``
(``C*`` the optimum), Dijkstra every cell closer than ``C*`` and none farther.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra
from test_planners_astar import independent_adjacency

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.planners.astar import AStarOptions, astar_search, cost_to_go, octile_field
from dmeda_ctrl.planners.base import PlanningProblem, planner
from dmeda_ctrl.planners.grid import grid_map

EPS = 1e-9  # distances are sums of 1, sqrt 2, sqrt 3: equal ones agree to ~1e-13


def _octile(a, b) -> float:
    """The octile distance from its definition: d1 >= d2 (>= d3) the sorted |differences|,
    d1 + (sqrt 2 - 1) d2 (+ (sqrt 3 - sqrt 2) d3)."""
    d = sorted((abs(x - y) for x, y in zip(a, b)), reverse=True)
    out = d[0] + (math.sqrt(2) - 1) * d[1]
    return out + (math.sqrt(3) - math.sqrt(2)) * d[2] if len(d) == 3 else out


def _cells(blocked: np.ndarray) -> list[tuple[int, ...]]:
    """Coordinates (x, y[, z]) of every cell in linear-index order."""
    return [tuple(int(v) for v in np.unravel_index(i, blocked.shape)[::-1]) for i in range(blocked.size)]


@pytest.mark.parametrize(
    "shape, density, seed",
    [((14, 17), 0.25, 0), ((9, 23), 0.15, 1), ((5, 6, 7), 0.2, 2), ((4, 9, 3), 0.1, 3)],
)
def test_astar_and_dijkstra_expand_exactly_the_cells_the_theory_says(shape, density, seed):
    rng = np.random.default_rng(seed)
    blocked = rng.random(shape) < density
    grid = grid_map(blocked)
    cells = _cells(blocked)
    adj = independent_adjacency(blocked)
    free = np.flatnonzero(~blocked.ravel())
    checked = 0
    for s in rng.choice(free, size=5, replace=False):
        dist = dijkstra(adj, indices=int(s))
        for g in rng.choice(free, size=4, replace=False):
            if g == s or math.isinf(dist[g]):
                continue
            best = dist[g]
            h = np.array([_octile(c, cells[g]) for c in cells])
            f = dist + h
            res = astar_search(grid, int(s), int(g))
            assert res.length == pytest.approx(best, abs=EPS)
            must, may = int(np.sum(f < best - EPS)), int(np.sum(f <= best + EPS))
            assert must + 1 <= res.expanded <= may, (s, g)  # +1: the goal itself
            dij = astar_search(grid, int(s), int(g), heuristic=False)
            assert dij.length == pytest.approx(best, abs=EPS)
            must, may = int(np.sum(dist < best - EPS)), int(np.sum(dist <= best + EPS))
            assert must + 1 <= dij.expanded <= may, (s, g)
            checked += 1
    assert checked >= 8


@pytest.mark.parametrize(
    "shape, start, goal",
    [
        ((9, 12), (0, 0), (11, 4)),
        ((9, 12), (10, 8), (1, 2)),
        ((9, 12), (3, 0), (3, 8)),
        ((9, 12), (8, 5), (0, 0)),  # goal index 0 is a goal, not the "no goal" sentinel
        ((6, 7, 8), (5, 6, 4), (0, 0, 0)),
        ((6, 7, 8), (0, 0, 0), (7, 3, 5)),
        ((6, 7, 8), (6, 6, 1), (0, 2, 4)),
    ],
)
def test_astar_on_an_empty_grid_expands_only_its_path(shape, start, goal):
    """With the exact (octile) heuristic and ties broken towards the larger g, A* walks
    straight to the goal: one expansion per path cell, and the optimum is the octile distance."""
    grid = grid_map(np.zeros(shape, dtype=bool))
    res = astar_search(grid, grid.index(start), grid.index(goal))
    assert res.length == pytest.approx(_octile(start, goal), abs=1e-12)
    assert res.expanded == res.path.size
    assert grid.cells(res.path)[0] == start and grid.cells(res.path)[-1] == goal
    assert grid.path_length(grid.cells(res.path)) == pytest.approx(res.length, abs=1e-12)


def test_unreachable_goal_expands_the_start_component():
    blocked = np.zeros((5, 7), dtype=bool)
    blocked[:, 3] = True  # a wall: the left part has 5 x 3 = 15 cells
    grid = grid_map(blocked)
    for heuristic in (True, False):
        res = astar_search(grid, grid.index((0, 0)), grid.index((6, 4)), heuristic=heuristic)
        assert not res.found and math.isinf(res.length) and res.path.size == 0
        assert res.expanded == 15
    field = cost_to_go(grid, grid.index((6, 4)))
    assert np.isinf(field[[grid.index((x, y)) for x in range(3) for y in range(5)]]).all()


@pytest.mark.parametrize("shape", [(4, 6), (3, 4, 5)])
def test_octile_field_by_hand(shape):
    grid = grid_map(np.zeros(shape, dtype=bool))
    cells = _cells(np.zeros(shape, dtype=bool))
    goal = len(cells) // 3
    want = np.array([_octile(c, cells[goal]) for c in cells])
    np.testing.assert_allclose(octile_field(grid, goal), want, rtol=0, atol=1e-12)
    # on an empty grid it is the exact cost to go (the independent Dijkstra)
    np.testing.assert_allclose(cost_to_go(grid, goal), want, rtol=0, atol=1e-9)


def test_astar_planner_options_and_result():
    with pytest.raises(
        ConfigError, match="A\\* heuristic must be 'octile' or 'none' \\(Dijkstra\\), got 'manhattan'"
    ):
        AStarOptions(heuristic="manhattan")
    blocked = np.zeros((8, 10), dtype=bool)
    blocked[2:7, 4] = True
    problem = PlanningProblem(grid_map(blocked), (0, 4), (9, 4))
    a = planner("astar").solve(problem)
    d = planner("astar", heuristic="none").solve(problem)
    raw = astar_search(problem.grid, problem.start_index, problem.goal_index)
    assert a.found and a.length == pytest.approx(raw.length, abs=1e-12) == pytest.approx(d.length, abs=1e-12)
    assert a.iterations == 1 and a.history == [raw.length]
    assert a.info["expanded"] == raw.expanded < d.info["expanded"]
    assert a.heuristic == "octile" and d.heuristic == "none"


@pytest.mark.parametrize("shape, seed", [((8, 9), 0), ((4, 4, 4), 3)])
def test_astar_expansions_on_every_pair_of_a_small_map(shape, seed):
    """Every start/goal pair of a small random map: the A* and Dijkstra optimum is scipy's
    Dijkstra distance, no cell with ``g + h > C*`` is ever expanded (a heap whose order is
    broken -- a stale position after a pop, say -- expands one too many somewhere), and the
    full backward Dijkstra of :func:`cost_to_go` is scipy's distance field (the graph is
    symmetric).  Exhaustive on purpose: a heap fault shows only for some pairs."""
    blocked = np.random.default_rng(seed).random(shape) < 0.3
    grid = grid_map(blocked)
    cells = _cells(blocked)
    adj = independent_adjacency(blocked)
    free = [int(i) for i in np.flatnonzero(~blocked.ravel())]
    octile = {g: np.array([_octile(c, cells[g]) for c in cells]) for g in free}
    pairs = 0
    for s in free:
        dist = dijkstra(adj, indices=s)
        np.testing.assert_allclose(cost_to_go(grid, s), dist, rtol=0, atol=EPS)
        for g in free:
            if g == s:
                continue
            for heuristic in (True, False):
                res = astar_search(grid, s, g, heuristic=heuristic)
                best = dist[g]
                if math.isinf(best):
                    assert not res.found
                    continue
                assert res.length == pytest.approx(best, abs=EPS)
                f = dist + (octile[g] if heuristic else 0.0)
                must, may = int(np.sum(f < best - EPS)), int(np.sum(f <= best + EPS))
                assert must + 1 <= res.expanded <= may, (s, g, heuristic)
                pairs += 1
    assert pairs >= 1000


# ------------------------------------------------------------------ MMAS
def _mmas(**kw):
    return planner("mmas", **kw)


def test_mmas_initial_pheromone_is_tau_max_of_the_octile_bound():
    from dmeda_ctrl.planners.mmas import new_colony

    grid = grid_map(np.zeros((6, 10), dtype=bool))
    o = _mmas(q=2.0).options
    far = new_colony(PlanningProblem(grid, (0, 0), (6, 3)), o, 4, 0.25, None)
    bound = 6 + 3 * (math.sqrt(2) - 1)
    np.testing.assert_allclose(far.tau, 2.0 / (0.25 * bound), rtol=1e-15)
    near = new_colony(PlanningProblem(grid, (0, 0), (1, 0)), o, 4, 0.25, None)
    np.testing.assert_allclose(near.tau, 2.0 / 0.25, rtol=1e-15)  # octile 1: the bound's floor
    warm = np.arange(grid.neighbours.size, dtype=float).reshape(grid.neighbours.shape)
    given = new_colony(PlanningProblem(grid, (0, 0), (6, 3)), o, 4, 0.25, warm)
    np.testing.assert_array_equal(given.tau, warm)
    assert given.tau is not warm


def _corridor():
    """A 1 x 12 corridor: the only path is the 11 steps to the right (length 11)."""
    return PlanningProblem(grid_map(np.zeros((1, 12), dtype=bool)), (0, 0), (11, 0))


@pytest.mark.parametrize("reinit_after", [1, 100])
def test_mmas_pheromone_on_a_corridor_by_hand(reinit_after):
    """τ0 = Q/(ρ·11) = τ_max. On-path edges: min((1−ρ)τ + Q/11, τ_max) = τ_max; every other
    entry evaporates to (1−ρ)³ τ0 after three iterations (still above τ_min = τ_max/50), unless
    a stagnant iteration re-initialises everything to Q/(ρ L_best) = τ0."""
    problem = _corridor()
    p = _mmas(n_ants=2, rho=0.2, q=1.5, local_search="none", reinit_after=reinit_after)
    p = planner("mmas", p.options, termination={"max_iterations": 3, "stagnation": None})
    res = p.solve(problem, seed=3)
    assert res.found and res.length == pytest.approx(11.0, abs=1e-12) and res.iterations == 3
    tau0 = 1.5 / (0.2 * 11.0)
    tau = res.pheromone
    grid = problem.grid
    right = int(np.flatnonzero((grid.dirs == [1, 0]).all(axis=1))[0])
    on = np.zeros(tau.shape, dtype=bool)
    on[np.arange(11), right] = True
    if reinit_after == 1:  # every iteration is stagnant after the first
        np.testing.assert_allclose(tau, tau0, rtol=1e-15)
    else:
        np.testing.assert_allclose(tau[on], tau0, rtol=1e-15)
        np.testing.assert_allclose(tau[~on], 0.8**3 * tau0, rtol=1e-12)
    assert res.info["walks"] == 6 and res.info["history_walks"] == [2, 4, 6]
    assert res.info["trace_walks"] == [2, 4, 6] and res.info["trace_best"] == [11.0] * 3
    assert res.info["local_search_calls"] == 0 and res.history == [11.0] * 3


def test_mmas_stagnation_counts_iterations_without_improvement():
    p = planner(
        "mmas",
        _mmas(n_ants=2, local_search="none").options,
        termination={"max_iterations": 50, "stagnation": 2},
    )
    res = p.solve(_corridor(), seed=0)
    assert res.iterations == 3  # best found in the first, then two without improvement


def test_mmas_walk_budget_is_met_exactly_in_the_last_iteration():
    p = planner("mmas", _mmas(n_ants=4).options, termination={"max_evaluations": 10, "stagnation": None})
    blocked = np.zeros((9, 9), dtype=bool)
    blocked[2:8, 4] = True
    res = p.solve(PlanningProblem(grid_map(blocked), (0, 4), (8, 4)), seed=1)
    assert res.info["walks"] == 10 and res.info["history_walks"] == [4, 8, 10] and res.iterations == 3


def test_mmas_update_deposits_for_the_global_or_the_iteration_best():
    """One iteration by hand: τ ← clip((1−ρ)τ + Q/L on the depositing ant's edges,
    [τ_max/a, τ_max]) with τ_max = Q/(ρ L_best); the depositing ant is the global best with
    ``deposit="global"`` and the iteration's best ant otherwise (1e-12 relative)."""
    from dmeda_ctrl.planners.mmas import mmas_iteration, new_colony

    rng = np.random.default_rng(4)
    blocked = rng.random((14, 14)) < 0.25
    blocked[0, 0] = blocked[13, 13] = False
    problem = PlanningProblem(grid_map(blocked), (0, 0), (13, 13))
    for deposit in ("global", "iteration"):
        o = _mmas(deposit=deposit, n_ants=4, local_search="none", q=2.0, tau_ratio=7.0).options
        colony = new_colony(problem, o, 4, o.rho, None)
        differ = 0
        for _ in range(10):
            before = colony.tau.copy()
            got = mmas_iteration(colony, 4, (o.alpha, o.beta, o.rho, o.q0), o, rng)
            a = int(np.argmin(colony.lengths[:4]))
            assert got == colony.lengths[a] >= colony.best_length - 1e-12
            if deposit == "global":
                path, dirs, length = colony.best_path, colony.best_dirs, colony.best_length
            else:
                path, dirs, length = colony.ant(a)
            differ += length > colony.best_length + 1e-9
            tau_max = o.q / (o.rho * colony.best_length)
            want = (1 - o.rho) * before
            for s in range(path.size - 1):
                want[path[s], dirs[s]] += o.q / length
            np.testing.assert_allclose(colony.tau, np.clip(want, tau_max / 7.0, tau_max), rtol=1e-12)
        if deposit == "iteration":
            assert differ > 0  # the case that tells the two rules apart occurred


def test_mmas_iteration_deposits_for_the_improved_ant():
    """With local search the iteration returns the best length *after* improving the ants."""
    from dmeda_ctrl.planners.mmas import mmas_episode, mmas_iteration, new_colony

    rng = np.random.default_rng(2)
    blocked = rng.random((16, 16)) < 0.2
    blocked[0, 0] = blocked[15, 15] = False
    problem = PlanningProblem(grid_map(blocked), (0, 0), (15, 15))
    o = _mmas(n_ants=6, ls_ants=6, q0=0.0, beta=0.5).options
    colony = new_colony(problem, o, 6, o.rho, None)
    for _ in range(3):
        got = mmas_iteration(colony, 6, (o.alpha, o.beta, o.rho, o.q0), o, rng)
        assert got == float(np.min(colony.lengths[:6]))
    # an exhausted budget sends no walk and returns inf
    assert mmas_episode(colony, 5, 6, (o.alpha, o.beta, o.rho, o.q0), o, rng, budget=colony.walks) == math.inf
    walls = np.zeros((5, 5), dtype=bool)
    walls[:, 2] = True
    shut = new_colony(PlanningProblem(grid_map(walls), (0, 0), (4, 4)), o, 6, o.rho, None)
    assert math.isnan(mmas_episode(shut, 3, 6, (o.alpha, o.beta, o.rho, o.q0), o, rng))
    assert shut.walks == 6  # stopped after the first, failed, iteration


@pytest.mark.parametrize(
    "change, message",
    [
        ({"n_ants": 0}, "n_ants"),
        ({"reinit_after": 0}, "reinit_after"),
        ({"alpha": 0.0}, "alpha"),
        ({"beta": -1.0}, "beta"),
        ({"rho": 1.0}, "rho"),
        ({"q0": 1.0}, "q0"),
        ({"q": 0.0}, "q"),
        ({"tau_ratio": 1.0}, "tau_ratio"),
        ({"epsilon": 0.0}, "epsilon"),
        ({"deposit": "best"}, "deposit must be 'iteration' or 'global', got 'best'"),
        ({"ls_window": 1}, "ls_window"),
        ({"ls_radius": -1}, "ls_radius"),
        ({"ls_radius": 9}, "ls_radius must be <= 8"),
        ({"ls_ants": 0}, "ls_ants"),
        ({"ls_passes": 0}, "ls_passes"),
    ],
)
def test_mmas_options_are_checked(change, message):
    with pytest.raises(ConfigError, match=message):
        _mmas(**change)


# ------------------------------------------------------------------ DE-MMACO
def _record_de(monkeypatch, problem, seed=0, termination=None, **options):
    """Run DE-MMACO recording every evaluation: (generation, target, θ, the population and
    fitness at that moment, the factor-schedule fraction) and each generation's end state."""
    from dmeda_ctrl.planners import demmaco

    algo = planner("de-mmaco", termination=termination, **options)
    real_eval, real_gen = demmaco.DEMMACOPlanner._evaluate, demmaco.DEMMACOPlanner._generation
    state: dict = {"gen": 0, "pop": None, "fit": None, "frac": None, "i": 0}
    evals, gens = [], []

    def evaluate(self, colony, theta, rng):
        value = real_eval(self, colony, theta, rng)
        pop = None if state["pop"] is None else state["pop"].copy()
        fit = None if state["fit"] is None else state["fit"].copy()
        evals.append(
            (state["gen"], np.array(theta, dtype=float), pop, fit, state["frac"], value, colony.walks)
        )
        return value

    def generation(self, colony, pop, fit, frac, rng):
        state.update(gen=state["gen"] + 1, pop=pop, fit=fit, frac=frac)
        ok = real_gen(self, colony, pop, fit, frac, rng)
        gens.append((frac, pop.copy(), fit.copy()))
        return ok

    monkeypatch.setattr(demmaco.DEMMACOPlanner, "_evaluate", evaluate)
    monkeypatch.setattr(demmaco.DEMMACOPlanner, "_generation", generation)
    return algo, algo.solve(problem, seed=seed), evals, gens


def _de_problem():
    rng = np.random.default_rng(7)
    blocked = rng.random((12, 12)) < 0.2
    blocked[0, 0] = blocked[11, 11] = False
    return PlanningProblem(grid_map(blocked), (0, 0), (11, 11))


@pytest.mark.parametrize("cr", [0.0, 1.0])
def test_de_rand_1_bin_trials_and_greedy_selection(monkeypatch, cr):
    """Every trial is DE/rand/1/bin of the population it was built from: with CR = 1 the
    mutant clip(θ_r1 + F (θ_r2 − θ_r3)) of some distinct r1, r2, r3 ≠ i, with CR = 0 the
    target with one coordinate (j_rand) taken from such a mutant; F_g follows the linear
    schedule; a trial replaces its target iff it is not worse (1e-12)."""
    box = ((0.5, 3.0), (1.0, 6.0), (0.05, 0.5), (0.0, 0.9))
    algo, res, evals, gens = _record_de(
        monkeypatch, _de_problem(), termination={"max_iterations": 3, "stagnation": None},
        population=5, n_ants=2, episode_iterations=1, cr_min=cr, cr_max=cr, f_max=0.9, f_min=0.3,
        local_search="none", bounds=box,
    )  # fmt: skip
    lo, hi = np.array([b[0] for b in box]), np.array([b[1] for b in box])
    initial = [e for e in evals if e[0] == 0]
    assert len(initial) == 5 and all(((lo <= e[1]) & (e[1] <= hi)).all() for e in initial)
    trials = [e for e in evals if e[0] > 0]
    assert len(trials) == 15 and [g[0] for g in gens] == [0.0, 0.5, 1.0]
    for k, (gen, theta, pop, fit, frac, value, _) in enumerate(trials):
        i = k % 5
        f = 0.9 - 0.6 * frac
        others = [j for j in range(5) if j != i]
        mutants = [
            np.clip(pop[a] + f * (pop[b] - pop[c]), lo, hi)
            for a in others for b in others for c in others if len({a, b, c}) == 3
        ]  # fmt: skip
        if cr == 1.0:
            assert any(np.allclose(theta, m, rtol=0, atol=1e-12) for m in mutants), k
        else:
            differ = np.flatnonzero(np.abs(theta - pop[i]) > 1e-12)
            assert differ.size <= 1
            assert any(np.allclose(theta[differ], m[differ], rtol=0, atol=1e-12) for m in mutants)
        after = gens[gen - 1][1] if i == 4 else trials[k + 1][2]  # the population after this target
        after_fit = gens[gen - 1][2] if i == 4 else trials[k + 1][3]
        if value <= fit[i]:
            np.testing.assert_array_equal(after[i], theta)
            assert after_fit[i] == value
        else:
            np.testing.assert_array_equal(after[i], pop[i])
            assert after_fit[i] == fit[i]
    assert res.info["generations"] == 3 and res.iterations == 3
    best = int(np.argmin(gens[-1][2]))
    assert res.info["best_parameters"] == dict(zip(("alpha", "beta", "rho", "q0"), gens[-1][1][best]))


def test_de_schedule_spans_the_generations_the_walk_budget_allows(monkeypatch):
    """No max_iterations: G = budget // (walks per generation) − 1, so the fractions run
    0, 1/(G−1), ..., 1 and the last generation uses F_min; the budget is met exactly."""
    # 5 vectors x 2 ants x 2 iterations = 20 walks per generation; 200 walks -> G = 9
    algo, res, evals, gens = _record_de(
        monkeypatch, _de_problem(), termination={"max_evaluations": 200, "stagnation": None},
        population=5, n_ants=2, episode_iterations=2, local_search="none",
    )  # fmt: skip
    assert [g[0] for g in gens] == pytest.approx([k / 8 for k in range(9)], abs=1e-15)
    assert res.info["walks"] == 200 and evals[-1][6] == 200
    assert res.info["history_walks"] == [20 * (k + 1) for k in range(10)]
    assert len(res.history) == 10 and res.history == sorted(res.history, reverse=True)
    # a budget that is not a whole number of generations: the last one stops early
    algo, res, evals, gens = _record_de(
        monkeypatch, _de_problem(), termination={"max_evaluations": 130, "stagnation": None},
        population=5, n_ants=2, episode_iterations=2, local_search="none",
    )  # fmt: skip
    assert res.info["walks"] == 130 and len(evals) == 5 + 28  # the 28th trial gets 2 of its 4 walks
    # G = 130 // 20 - 1 = 5; the sixth, partial generation stays at the schedule's end (F_min,
    # CR_max) instead of extrapolating past it (it used 1.25: F = 0.275 < F_min)
    assert [g[0] for g in gens] == pytest.approx([0.0, 0.25, 0.5, 0.75, 1.0, 1.0], abs=1e-15)


def test_de_initial_pheromone_uses_the_middle_of_the_rho_box(monkeypatch):
    from dmeda_ctrl.planners import demmaco

    seen = []
    real = demmaco.new_colony

    def spy(problem, options, max_ants, rho, pheromone):
        seen.append(rho)
        return real(problem, options, max_ants, rho, pheromone)

    monkeypatch.setattr(demmaco, "new_colony", spy)
    box = ((0.5, 3.0), (1.0, 6.0), (0.1, 0.3), (0.0, 0.9))
    planner("de-mmaco", bounds=box, termination={"max_iterations": 1}).solve(_de_problem(), seed=0)
    assert seen == [pytest.approx(0.2, abs=1e-15)]


def test_de_generations_without_a_budget_and_stagnation(monkeypatch):
    from dmeda_ctrl.planners.demmaco import DEMMACOPlanner

    assert planner("de-mmaco", termination={"time_limit": 5.0})._generations() == 20
    assert planner("de-mmaco", termination={"max_iterations": 7})._generations() == 7
    # a tiny budget still gives G = 1 (6 vectors x 6 ants x 2 iterations = 72 > 50 walks)
    assert planner("de-mmaco", termination={"max_evaluations": 50})._generations() == 1
    assert isinstance(planner("de-mmaco"), DEMMACOPlanner)
    corridor = PlanningProblem(grid_map(np.zeros((1, 10), dtype=bool)), (0, 0), (9, 0))
    res = planner("de-mmaco", population=4, termination={"max_iterations": 50, "stagnation": 2}).solve(
        corridor, seed=0
    )
    assert res.iterations == 2 and res.length == pytest.approx(9.0, abs=1e-12)  # nothing to improve
