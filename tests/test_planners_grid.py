"""Grid maps and map/scenario I/O: move model, readers, writers, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import FIXTURES

from dmeda_ctrl.errors import MapError
from dmeda_ctrl.planners.grid import GridMap, grid_map, octile_distance
from dmeda_ctrl.planners.mapio import (
    load_map,
    parse_movingai_map,
    parse_text_grid,
    read_scenario,
    save_map,
)


def test_coordinates_and_indices_2d_and_3d():
    g = grid_map(np.zeros((3, 5)))
    assert g.size == (5, 3) and g.n_dirs == 8
    assert g.index((4, 2)) == 2 * 5 + 4
    assert g.cell(14) == (4, 2)
    g3 = grid_map(np.zeros((2, 3, 4)))
    assert g3.size == (4, 3, 2) and g3.n_dirs == 26
    assert g3.index((3, 2, 1)) == 1 * 12 + 2 * 4 + 3
    assert g3.cell(g3.index((1, 2, 1))) == (1, 2, 1)
    assert g3.cells(g3.indices([(0, 0, 0), (3, 2, 1)])) == [(0, 0, 0), (3, 2, 1)]


def test_no_corner_cutting_2d():
    # . #
    # . .     diagonal (0,0)->(1,1) passes (1,0) which is blocked
    g = grid_map(np.array([[0, 1], [0, 0]]))
    assert g.step_length((0, 0), (1, 1)) is None
    assert g.step_length((0, 0), (0, 1)) == 1.0
    g2 = grid_map(np.zeros((2, 2)))
    assert g2.step_length((0, 0), (1, 1)) == pytest.approx(math.sqrt(2))
    assert g2.step_length((0, 0), (0, 0)) is None


def test_no_corner_cutting_3d_needs_all_sub_steps():
    blocked = np.zeros((2, 2, 2), dtype=bool)
    g = grid_map(blocked)
    assert g.step_length((0, 0, 0), (1, 1, 1)) == pytest.approx(math.sqrt(3))
    # block the cell reached by the (1,1,0) sub-step: the triple diagonal must be refused
    blocked[0, 1, 1] = True
    g = grid_map(blocked)
    assert g.step_length((0, 0, 0), (1, 1, 1)) is None
    assert g.step_length((0, 0, 0), (1, 0, 1)) == pytest.approx(math.sqrt(2))


def test_octile_distance():
    assert octile_distance((0, 0), (3, 1)) == pytest.approx(2 + math.sqrt(2))
    assert octile_distance((0, 0, 0), (4, 2, 1)) == pytest.approx(2 + math.sqrt(2) + math.sqrt(3))


def test_validate_cell_messages():
    g = grid_map(np.array([[0, 1], [0, 0]]))
    with pytest.raises(MapError, match=r"start \(5,0\) is outside the 2x2 map"):
        g.validate_cell((5, 0), "start")
    with pytest.raises(MapError, match=r"goal \(1,0\) is inside an obstacle"):
        g.validate_cell((1, 0), "goal")
    with pytest.raises(MapError, match="3 coordinates but the map is 2-D"):
        g.validate_cell((0, 0, 0), "start")


def test_empty_and_bad_arrays():
    with pytest.raises(MapError, match="empty map"):
        grid_map(np.zeros((0, 4)))
    with pytest.raises(MapError, match="2-D or 3-D"):
        grid_map(np.zeros(5))
    with pytest.raises(MapError, match="NaN"):
        grid_map(np.array([[0.0, np.nan]]))


def test_inflation_grows_obstacles_by_radius():
    a = np.zeros((7, 7), dtype=bool)
    a[3, 3] = True
    g = grid_map(a).inflate(1.0)
    assert g.blocked.sum() == 5  # the centre and its 4 orthogonal neighbours
    g = grid_map(a).inflate(1.5)
    assert g.blocked.sum() == 9  # diagonal centres are at √2 <= 1.5
    assert grid_map(a, inflate=0.25, cell_size=0.5).blocked.sum() == 1


@pytest.mark.parametrize(
    ("inflate", "cell_size"),
    [(math.nan, 1.0), (-0.5, 1.0), (math.inf, 1.0), (0.0, 0.0), (0.0, math.nan), (0.5, -1.0)],
)
def test_grid_map_refuses_a_bad_inflation_even_when_it_would_not_inflate(inflate, cell_size):
    """A NaN or negative radius used to pass silently (``NaN > 0`` is false, so the map came
    back uninflated), as did any cell size with ``inflate=0``: both are now one-line errors."""
    with pytest.raises(
        MapError, match=r"inflate must be a finite radius >= 0 and cell_size a finite size > 0"
    ):
        grid_map(np.zeros((3, 3)), inflate=inflate, cell_size=cell_size)


def test_text_grid_errors_name_the_line(tmp_path):
    with pytest.raises(MapError, match=r"line 3: row has 2 cells, expected 3 \(ragged"):
        parse_text_grid("...\n.#.\n..\n")
    with pytest.raises(MapError, match=r"line 2, column 2: unknown map character 'x'"):
        parse_text_grid("...\n.x.\n")
    with pytest.raises(MapError, match="empty map"):
        parse_text_grid("\n\n")
    p = tmp_path / "bad.txt"
    p.write_text("..#\n.#\n")
    with pytest.raises(MapError, match=r"bad.txt, line 2"):
        load_map(p)
    empty = tmp_path / "empty.txt"
    empty.write_text("")
    with pytest.raises(MapError, match="empty map"):
        load_map(empty)


def test_movingai_parser_and_errors():
    text = "type octile\nheight 2\nwidth 3\nmap\n.GS\n@TW\n"
    arr = parse_movingai_map(text)
    assert arr.tolist() == [[False, False, False], [True, True, True]]
    with pytest.raises(MapError, match="height 3 but 2 map rows"):
        parse_movingai_map(text.replace("height 2", "height 3"))
    with pytest.raises(MapError, match=r"line 6, column 1: unknown map character '#'"):
        parse_movingai_map(text.replace("@TW", "#TW"))
    with pytest.raises(MapError, match="line 6: row has 2 cells"):
        parse_movingai_map(text.replace("@TW", "@T"))
    with pytest.raises(MapError, match="empty map"):
        parse_movingai_map("type octile\nheight 0\nwidth 0\nmap\n")


def test_round_trip_all_formats(tmp_path):
    rng = np.random.default_rng(3)
    g = grid_map(rng.random((6, 9)) < 0.3)
    for suffix in (".map", ".txt", ".npy", ".png"):
        p = save_map(g, tmp_path / f"m{suffix}")
        back = load_map(p)
        assert np.array_equal(back.blocked, g.blocked), suffix
    g3 = grid_map(rng.random((3, 4, 5)) < 0.3)
    assert np.array_equal(load_map(save_map(g3, tmp_path / "m3.npy")).blocked, g3.blocked)
    with pytest.raises(MapError, match="2-D maps only"):
        save_map(g3, tmp_path / "m3.map")


def test_npy_and_image_bad_input(tmp_path):
    p = tmp_path / "flat.npy"
    np.save(p, np.zeros(4))
    with pytest.raises(MapError, match="2-D or 3-D"):
        load_map(p)
    q = tmp_path / "junk.png"
    q.write_bytes(b"not a png")
    with pytest.raises(MapError, match="not an image"):
        load_map(q)
    with pytest.raises(MapError, match="not found"):
        load_map(tmp_path / "missing.map")


def test_fixture_map_and_scenario():
    g = load_map(FIXTURES / "maps" / "lak105d.map")
    assert g.size == (31, 25)
    problems = read_scenario(FIXTURES / "maps" / "lak105d.map.scen")
    assert len(problems) == 25
    p = problems[0]
    assert (p.width, p.height) == (31, 25) and p.line == 2
    assert all(g.is_free(q.start) and g.is_free(q.goal) for q in problems)


def test_scenario_errors(tmp_path):
    p = tmp_path / "s.scen"
    p.write_text("version 1\n0\tm.map\t3\t3\t0\t0\t2\n")
    with pytest.raises(MapError, match="line 2: expected 9 fields"):
        read_scenario(p)
    p.write_text("version 2\n")
    with pytest.raises(MapError, match="unsupported scenario version"):
        read_scenario(p)
    p.write_text("version 1\n")
    with pytest.raises(MapError, match="no problems"):
        read_scenario(p)


def test_path_length_and_validity():
    g = grid_map(np.array([[0, 0, 0], [0, 1, 0], [0, 0, 0]]))
    path = [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2)]
    assert g.is_valid_path(path)
    assert g.path_length(path) == pytest.approx(4.0)
    assert not g.is_valid_path([(0, 0), (1, 1)])
    with pytest.raises(MapError, match="not an allowed move"):
        g.path_length([(0, 0), (2, 2)])
    assert isinstance(g, GridMap) and "3x3" in repr(g)
