"""planners/mapio.py: reading and writing maps (text, MovingAI, .npy, images) and scenarios; bad
files are refused naming the line or the problem."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import FIXTURES

from dmeda_ctrl.errors import MapError
from dmeda_ctrl.planners.grid import grid_map
from dmeda_ctrl.planners.mapio import load_map, parse_movingai_map, parse_text_grid, read_scenario, save_map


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
