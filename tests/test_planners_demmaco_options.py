"""DE-MMACO's options (``planners/demmaco.py``, ``DEMMACOOptions``): limits, checks, defaults.

Written for the mutation runs of ``planners/mmas.py`` and ``planners/demmaco.py`` (issue
17): the box may reach every documented limit and is stored as float pairs, every option is
checked against its documented range (with the messages), names are normalised, and the
inner MMAS settings default as in ``MMASOptions``.
"""

from __future__ import annotations

import pytest
from test_planners_demmaco import BOX

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.planners.demmaco import DEMMACOOptions
from dmeda_ctrl.planners.localsearch import MAX_RADIUS
from dmeda_ctrl.planners.mmas import MMASOptions


# --------------------------------------------------------------------------- options
def test_bounds_may_reach_every_documented_limit():
    """The box may touch each limit: α in [1e-6, 10], β in [0, 20], ρ in [1e-6, 1 − 1e-6],
    q0 in [0, 1 − 1e-6].

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    box = ((1e-6, 10.0), (0.0, 20.0), (1e-6, 1.0 - 1e-6), (0.0, 1.0 - 1e-6))
    assert DEMMACOOptions(bounds=box).bounds == box


def test_bounds_are_stored_as_a_tuple_of_float_pairs():
    """Bounds given as lists of ints are normalised to ``((float, float), ...)``, so the
    frozen options stay hashable and compare equal to the same box given as floats.

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    o = DEMMACOOptions(bounds=[[1, 2], [0, 5], [0.1, 0.4], [0, 0.5]])
    assert o.bounds == ((1.0, 2.0), (0.0, 5.0), (0.1, 0.4), (0.0, 0.5))
    assert type(o.bounds) is tuple and all(type(b) is tuple for b in o.bounds)
    assert all(type(v) is float for b in o.bounds for v in b)
    assert hash(o) == hash(DEMMACOOptions(bounds=((1.0, 2.0), (0.0, 5.0), (0.1, 0.4), (0.0, 0.5))))


def test_the_inner_mmas_settings_default_as_in_mmas():
    """The docstring: q, tau_ratio, deposit, heuristic, epsilon, local_search and the ls_*
    settings are "as in MMASOptions" — the same defaults, so DE-MMACO and MMAS compare with
    the same inner colony unless told otherwise.

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    de, mmas = DEMMACOOptions(), MMASOptions()
    shared = ("q", "tau_ratio", "deposit", "heuristic", "epsilon", "local_search")
    shared += ("ls_window", "ls_radius", "ls_passes", "ls_ants")
    assert {k: getattr(de, k) for k in shared} == {k: getattr(mmas, k) for k in shared}


@pytest.mark.parametrize(
    "change",
    [
        {"population": 4},
        {"n_ants": 1},
        {"episode_iterations": 1},
        {"bounds": ((1e-6, 10.0), (0.0, 20.0), (1e-6, 1.0 - 1e-6), (0.0, 1.0 - 1e-6))},
        {"bounds": ((1.0, 1.0), (2.0, 2.0), (0.2, 0.2), (0.5, 0.5))},  # a point box
        {"f_max": 2.0, "f_min": 1e-9},
        {"cr_min": 0.0, "cr_max": 1.0},
        {"cr_min": 1.0, "cr_max": 0.0},
        {"q": 1e-9},
        {"tau_ratio": 1.0 + 1e-9},
        {"epsilon": 1e-9},
        {"ls_radius": 0, "ls_window": 2, "ls_ants": 1, "ls_passes": 1},
    ],
)
def test_de_options_accept_their_documented_limits(change):
    """Written against a mutation-run survivor of planners/demmaco.py."""
    o = DEMMACOOptions(**change)
    for key, value in change.items():
        if key == "bounds":
            assert o.bounds == tuple(tuple(float(v) for v in b) for b in value)
        else:
            assert getattr(o, key) == value


@pytest.mark.parametrize(
    "change, message",
    [
        ({"population": 3}, "population"),
        ({"n_ants": 0}, "n_ants"),
        ({"episode_iterations": 0}, "episode_iterations"),
        ({"bounds": 5}, r"bounds must be 4 \(low, high\) pairs, got 5"),
        ({"bounds": ((0.5, "x"),) * 4}, r"bounds must be 4 \(low, high\) pairs"),
        ({"bounds": BOX[:3]}, r"bounds must have 4 pairs for \('alpha', 'beta', 'rho', 'q0'\)"),
        ({"bounds": ((0.0, 3.0),) + BOX[1:]}, r"bounds of alpha must satisfy 1e-06 <= low"),
        ({"bounds": ((0.5, 10.5),) + BOX[1:]}, "bounds of alpha"),
        ({"bounds": (BOX[0], (-0.1, 6.0)) + BOX[2:]}, "bounds of beta"),
        ({"bounds": (BOX[0], (1.0, 20.5)) + BOX[2:]}, "bounds of beta"),
        ({"bounds": BOX[:2] + ((0.0, 0.5), BOX[3])}, "bounds of rho"),
        ({"bounds": BOX[:2] + ((0.1, 1.0), BOX[3])}, "bounds of rho"),
        ({"bounds": BOX[:3] + ((-0.1, 0.9),)}, "bounds of q0"),
        ({"bounds": BOX[:3] + ((0.0, 1.0),)}, "bounds of q0"),
        ({"bounds": ((3.0, 0.5),) + BOX[1:]}, r"bounds of alpha .* got \(3.0, 0.5\)"),
        ({"f_max": 0.0}, "f_max"),
        ({"f_min": 2.5}, "f_min"),
        ({"cr_min": -0.1}, "cr_min"),
        ({"cr_max": 1.1}, "cr_max"),
        ({"q": 0.0}, "q"),
        ({"tau_ratio": 1.0}, "tau_ratio"),
        ({"epsilon": 0.0}, "epsilon"),
        ({"deposit": "best"}, "deposit must be 'iteration' or 'global', got 'best'"),
        ({"ls_radius": MAX_RADIUS + 1}, "ls_radius must be <="),
    ],
)
def test_de_options_are_checked(change, message):
    """Written against a mutation-run survivor of planners/demmaco.py."""
    with pytest.raises(ConfigError, match=message):
        DEMMACOOptions(**change)


def test_de_options_normalise_names_and_document_defaults():
    """Written against a mutation-run survivor of planners/demmaco.py."""
    assert DEMMACOOptions(heuristic="field").heuristic == "cost-to-go"
    assert DEMMACOOptions(local_search=False).local_search == "none"
    o = DEMMACOOptions()
    assert (o.heuristic, o.local_search, o.deposit) == ("detour", "window", "iteration")
    assert o.epsilon == MMASOptions().epsilon  # "as in MMASOptions"
