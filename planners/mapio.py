"""Reading and writing grid maps and Moving AI scenario files.

Formats (those ``dmeda plan`` reads):

* Moving AI ``.map``: ``type octile`` / ``height H`` / ``width W`` / ``map`` then H rows of
  W characters; passable ``.`` ``G`` ``S``, blocked ``@`` ``O`` ``T`` ``W``.
* text grid: one row per line, ``.`` free, ``#`` or ``@`` blocked (y = 0 is the first line).
* ``.npy``: 2-D ``(H, W)`` or 3-D ``(D, H, W)`` array, nonzero = blocked.
* PNG (any image pillow reads): grey level < 128 = blocked (dark = obstacle).
* Moving AI scenario (``.scen``): ``version 1`` then tab-separated
  ``bucket map width height start_x start_y goal_x goal_y optimal_length``.

Every malformed input raises :class:`~dmeda_ctrl.errors.MapError` with one line naming
the file and, for text formats, the line number.  Inputs are bounded before anything is
decoded: only regular files up to the ``input_bytes`` limit are read
(:func:`dmeda_ctrl.io.read_bytes_file`), and a map's cell count — from the ``.map`` header,
the ``.npy`` header or the image header — is checked against the ``cells`` limit
(:class:`~dmeda_ctrl.errors.LimitError`, raised with ``DMEDA_MAX_CELLS``) before its cells
are allocated.  Scenario lines are validated against the map they are run on.
"""

from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dmeda_ctrl.errors import LimitError, MapError
from dmeda_ctrl.io import atomic_path, atomic_write_text, read_bytes_file, read_text_file
from dmeda_ctrl.limits import check_limit

from .grid import GridMap, grid_map

__all__ = [
    "load_map",
    "read_movingai_map",
    "read_text_grid",
    "read_npy_map",
    "read_image_map",
    "parse_movingai_map",
    "parse_text_grid",
    "save_map",
    "format_text_grid",
    "format_movingai_map",
    "ScenarioProblem",
    "read_scenario",
]

MOVINGAI_FREE = frozenset(".GS")
MOVINGAI_BLOCKED = frozenset("@OTW")
TEXT_FREE = frozenset(".")
TEXT_BLOCKED = frozenset("#@")


def _read_text(path: Path, what: str = "map file") -> str:
    return read_text_file(path, what, error=MapError)


def _check_cells(shape: tuple[int, ...], where: str) -> None:
    check_limit(
        "cells", math.prod(int(n) for n in shape), f"{where} ({' x '.join(str(n) for n in shape)} cells)"
    )


def _rows_to_array(
    rows: list[tuple[int, str]], free: frozenset, blocked: frozenset, where: str
) -> np.ndarray:
    if not rows:
        raise MapError(f"{where}: empty map (no rows)")
    width = len(rows[0][1])
    if width == 0:
        raise MapError(f"{where}: empty map (first row has no cells)")
    _check_cells((len(rows), width), where)
    arr = np.zeros((len(rows), width), dtype=bool)
    for r, (lineno, text) in enumerate(rows):
        if len(text) != width:
            raise MapError(
                f"{where}, line {lineno}: row has {len(text)} cells, expected {width} (ragged map)"
            )
        for c, ch in enumerate(text):
            if ch in blocked:
                arr[r, c] = True
            elif ch not in free:
                allowed = "".join(sorted(free | blocked))
                raise MapError(
                    f"{where}, line {lineno}, column {c + 1}: unknown map character "
                    f"{ch!r} (allowed: {allowed})"
                )
    return arr


def parse_text_grid(text: str, where: str = "text grid") -> np.ndarray:
    """Boolean obstacle array from text-grid content (``.`` free, ``#``/``@`` blocked).

    Trailing whitespace on a line and blank lines at the end are ignored; blank lines
    inside the grid make it ragged.

    Parameters
    ----------
    text : str
        File contents.
    where : str
        Source name for error messages.

    Returns
    -------
    np.ndarray
        ``(H, W)`` booleans, True = blocked, one row per line: input for
        :func:`~dmeda_ctrl.planners.grid.grid_map`.

    Raises
    ------
    MapError
        An unknown character or a ragged row, with its line number.

    Examples
    --------
    >>> from dmeda_ctrl.planners import grid_map
    >>> from dmeda_ctrl.planners.mapio import parse_text_grid
    >>> grid_map(parse_text_grid("....\\n.##.\\n....\\n"), name="wall")
    GridMap('wall', 4x3, 16.7% blocked)
    """
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    rows = [(i + 1, line.rstrip()) for i, line in enumerate(lines)]
    return _rows_to_array(rows, TEXT_FREE, TEXT_BLOCKED, where)


def parse_movingai_map(text: str, where: str = "Moving AI map") -> np.ndarray:
    """Boolean obstacle array from Moving AI ``.map`` content (header checked).

    Parameters
    ----------
    text : str
        File contents.
    where : str
        Source name for error messages.

    Returns
    -------
    np.ndarray
        ``(height, width)`` booleans, True = blocked.

    Raises
    ------
    MapError
        A bad header, a body that disagrees with it or an unknown character, with its
        line number.
    """
    lines = text.splitlines()
    header: dict[str, str] = {}
    body_start = None
    for i, line in enumerate(lines):
        words = line.split()
        if not words:
            continue
        if words[0] == "map" and len(words) == 1:
            body_start = i + 1
            break
        if len(words) != 2 or words[0] not in ("type", "height", "width"):
            raise MapError(
                f"{where}, line {i + 1}: expected 'type', 'height', 'width' or 'map' "
                f"header, got {line.strip()!r}"
            )
        header[words[0]] = words[1]
    if body_start is None:
        raise MapError(f"{where}: missing 'map' line after the header")
    try:
        height, width = int(header["height"]), int(header["width"])
    except KeyError as exc:
        raise MapError(f"{where}: header lacks {exc.args[0]!r}") from None
    except ValueError:
        raise MapError(f"{where}: height/width must be integers") from None
    if height <= 0 or width <= 0:
        raise MapError(f"{where}: empty map (height {height}, width {width})")
    _check_cells((height, width), where)
    body = lines[body_start:]
    while body and not body[-1].strip():
        body.pop()
    if len(body) != height:
        raise MapError(f"{where}: header says height {height} but {len(body)} map rows follow")
    rows = [(body_start + 1 + i, line.rstrip("\r\n")) for i, line in enumerate(body)]
    arr = _rows_to_array(rows, MOVINGAI_FREE, MOVINGAI_BLOCKED, where)
    if arr.shape[1] != width:
        raise MapError(
            f"{where}, line {body_start + 1}: row has {arr.shape[1]} cells, header says width {width}"
        )
    return arr


def read_movingai_map(path: str | os.PathLike[str]) -> GridMap:
    """Read a Moving AI ``.map`` file.

    Parameters
    ----------
    path : str | os.PathLike[str]
        Moving AI ``.map`` file.

    Returns
    -------
    GridMap
        Named after the file.
    """
    p = Path(path)
    return GridMap(parse_movingai_map(_read_text(p), where=str(p)), name=p.name)


def read_text_grid(path: str | os.PathLike[str]) -> GridMap:
    """Read a text grid file (``.`` free, ``#``/``@`` blocked).

    Parameters
    ----------
    path : str | os.PathLike[str]
        Text grid file.

    Returns
    -------
    GridMap
        Named after the file.
    """
    p = Path(path)
    return GridMap(parse_text_grid(_read_text(p), where=str(p)), name=p.name)


def read_npy_map(path: str | os.PathLike[str]) -> GridMap:
    """Read a ``.npy`` occupancy array (2-D or 3-D, nonzero = blocked).

    Parameters
    ----------
    path : str | os.PathLike[str]
        ``.npy`` array file (2-D or 3-D).

    Returns
    -------
    GridMap
        Named after the file.
    """
    p = Path(path)
    buf = io.BytesIO(read_bytes_file(p, "map file", error=MapError))
    try:
        version = np.lib.format.read_magic(buf)
        if version == (1, 0):
            shape, _fortran, dtype = np.lib.format.read_array_header_1_0(buf)
        elif version == (2, 0):
            shape, _fortran, dtype = np.lib.format.read_array_header_2_0(buf)
        else:
            raise ValueError(f"unsupported .npy format version {version}")
    except (ValueError, OSError, SyntaxError) as exc:
        raise MapError(f"{p}: not a plain .npy array ({' '.join(str(exc).split())})") from None
    if len(shape) not in (2, 3):
        raise MapError(f"{p}: .npy map must be 2-D or 3-D, got shape {shape}")
    if dtype.kind not in "biuf":
        raise MapError(f"{p}: .npy map must hold numbers or booleans, got dtype {dtype}")
    _check_cells(shape, str(p))
    buf.seek(0)
    try:
        arr = np.load(buf, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise MapError(f"{p}: not a plain .npy array ({' '.join(str(exc).split())})") from None
    return grid_map(arr, name=p.name)


def read_image_map(path: str | os.PathLike[str], threshold: int = 128) -> GridMap:
    """Read an image (PNG, ...) as a map: grey level below *threshold* = blocked.

    Parameters
    ----------
    path : str | os.PathLike[str]
        PNG image file.
    threshold : int
        Grey level below which a pixel is an obstacle.

    Returns
    -------
    GridMap
        Named after the file.
    """
    from PIL import Image, UnidentifiedImageError

    p = Path(path)
    data = read_bytes_file(p, "map file", error=MapError)
    pillow_limit = Image.MAX_IMAGE_PIXELS
    try:
        # the cells limit decides (checked on the header below): pillow's own bomb check is off
        Image.MAX_IMAGE_PIXELS = None
        with Image.open(io.BytesIO(data)) as img:
            width, height = img.size
            _check_cells((height, width), str(p))
            grey = np.asarray(img.convert("L"))
    except LimitError:
        raise
    except UnidentifiedImageError:
        raise MapError(f"{p}: not an image pillow can read") from None
    except MemoryError:
        raise LimitError(f"{p}: not enough memory to decode the image (set DMEDA_MAX_CELLS lower)") from None
    except (OSError, ValueError, SyntaxError) as exc:
        raise MapError(f"{p}: cannot decode the image ({' '.join(str(exc).split())})") from None
    finally:
        Image.MAX_IMAGE_PIXELS = pillow_limit
    if grey.size == 0:
        raise MapError(f"{p}: empty image")
    return GridMap(grey < threshold, name=p.name)


def load_map(path: str | os.PathLike[str]) -> GridMap:
    """Read a map, choosing the reader from the suffix (and the content for text files).

    ``.npy`` -> :func:`read_npy_map`; ``.png/.bmp/.gif/.jpg`` -> :func:`read_image_map`;
    ``.map`` or a file starting with ``type`` -> :func:`read_movingai_map`; anything else
    -> :func:`read_text_grid`.

    Parameters
    ----------
    path : str | os.PathLike[str]
        Map file (format from the extension).

    Returns
    -------
    GridMap
        Named after the file.

    Raises
    ------
    MapError
        A missing file, a folder or content the chosen reader refuses (the message names
        the file).

    See Also
    --------
    save_map : writes a map in any of these formats.
    read_scenario : the problems of a Moving AI scenario file.
    dmeda_ctrl.planners.grid.grid_map : a map from an array.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from dmeda_ctrl.planners import grid_map, load_map, save_map
    >>> grid = grid_map([[0, 0, 0, 0],
    ...                  [0, 1, 1, 0],
    ...                  [0, 0, 0, 0]])
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     written = save_map(grid, Path(folder) / "wall.map")
    ...     print(written.read_text(), end="")
    ...     back = load_map(written)
    type octile
    height 3
    width 4
    map
    ....
    .@@.
    ....
    >>> back, bool((back.blocked == grid.blocked).all())
    (GridMap('wall.map', 4x3, 16.7% blocked), True)
    """
    p = Path(path)
    if not p.exists():
        raise MapError(f"map file not found: {p}")
    if p.is_dir():
        raise MapError(f"map path is a directory: {p}")
    suffix = p.suffix.lower()
    if suffix == ".npy":
        return read_npy_map(p)
    if suffix in (".png", ".bmp", ".gif", ".jpg", ".jpeg", ".tif", ".tiff"):
        return read_image_map(p)
    text = _read_text(p)
    if suffix == ".map" or text.lstrip().startswith("type "):
        return GridMap(parse_movingai_map(text, where=str(p)), name=p.name)
    return GridMap(parse_text_grid(text, where=str(p)), name=p.name)


def format_text_grid(grid: GridMap) -> str:
    """Text-grid form of a 2-D map (``.`` free, ``#`` blocked).

    Parameters
    ----------
    grid : GridMap
        The map.

    Returns
    -------
    str
        One line per row of ``blocked`` (y down), ending in a newline; what
        :func:`parse_text_grid` reads back.
    """
    _require_2d(grid, "text grid")
    return "\n".join("".join("#" if b else "." for b in row) for row in grid.blocked) + "\n"


def format_movingai_map(grid: GridMap) -> str:
    """Moving AI ``.map`` form of a 2-D map (``.`` free, ``@`` blocked).

    Parameters
    ----------
    grid : GridMap
        The map.

    Returns
    -------
    str
        The ``type octile`` header and one line per row; what :func:`parse_movingai_map`
        reads back.
    """
    _require_2d(grid, "Moving AI map")
    h, w = grid.shape
    body = "\n".join("".join("@" if b else "." for b in row) for row in grid.blocked)
    return f"type octile\nheight {h}\nwidth {w}\nmap\n{body}\n"


def _require_2d(grid: GridMap, fmt: str) -> None:
    if grid.ndim != 2:
        raise MapError(f"the {fmt} format holds 2-D maps only; save 3-D maps as .npy")


def save_map(grid: GridMap, path: str | os.PathLike[str]) -> Path:
    """Write *grid* (atomically); format from the suffix: ``.map``, ``.npy``, ``.png``, else text.

    Parameters
    ----------
    grid : GridMap
        The map.
    path : str | os.PathLike[str]
        Output file (format from the extension).

    Returns
    -------
    Path
        *path*, written atomically (complete or not at all).

    Raises
    ------
    MapError
        A 3-D map for a 2-D format (text, ``.map``, ``.png``).

    See Also
    --------
    load_map : reads it back.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".npy":
        with atomic_path(p) as tmp, open(tmp, "wb") as fh:
            np.save(fh, grid.blocked.astype(np.uint8))
        return p
    if suffix == ".png":
        from PIL import Image

        _require_2d(grid, "PNG")
        with atomic_path(p) as tmp:
            Image.fromarray(np.where(grid.blocked, 0, 255).astype(np.uint8), mode="L").save(tmp, format="PNG")
        return p
    if suffix == ".map":
        return atomic_write_text(p, format_movingai_map(grid))
    return atomic_write_text(p, format_text_grid(grid))


@dataclass(frozen=True)
class ScenarioProblem:
    """One line of a Moving AI scenario file.

    ``optimal_length == 0`` with ``start != goal`` marks an unreachable goal (gppc2021).
    """

    bucket: int
    map: str
    width: int
    height: int
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal_length: float
    line: int

    @property
    def unreachable(self) -> bool:
        """True when the file marks the goal as unreachable (length 0, start != goal)."""
        return self.optimal_length == 0 and self.start != self.goal


def _scenario_line(
    p: Path, lineno: int, line: str, map_name: str | None, shape: tuple[int, ...] | None
) -> ScenarioProblem:
    """Parse and validate one scenario line (``lineno`` is 1-based)."""
    where = f"{p}, line {lineno}"
    fields = line.split("\t") if "\t" in line else line.split()
    fields = [f.strip() for f in fields]
    if len(fields) != 9:
        raise MapError(
            f"{where}: expected 9 fields (bucket map width height sx sy gx gy optimal_length), got {len(fields)}"
        )
    try:
        bucket, width, height, sx, sy, gx, gy = (int(fields[j]) for j in (0, 2, 3, 4, 5, 6, 7))
        opt = float(fields[8])
    except ValueError:
        raise MapError(f"{where}: non-numeric field in {line.strip()!r}") from None
    if not math.isfinite(opt) or opt < 0:
        raise MapError(f"{where}: optimal length must be finite and >= 0, got {fields[8]!r}")
    if width < 1 or height < 1:
        raise MapError(f"{where}: map width and height must be >= 1, got {width} x {height}")
    for name, (x, y) in (("start", (sx, sy)), ("goal", (gx, gy))):
        if not (0 <= x < width and 0 <= y < height):
            raise MapError(f"{where}: {name} ({x}, {y}) lies outside the {width} x {height} map")
    if map_name is not None and Path(fields[1]).name != Path(map_name).name:
        raise MapError(f"{where}: the line is for map {fields[1]!r}, not {Path(map_name).name!r}")
    if shape is not None and tuple(shape) != (height, width):
        raise MapError(
            f"{where}: the line is for a {width} x {height} map, the map is "
            f"{' x '.join(str(n) for n in reversed(tuple(shape)))}"
        )
    return ScenarioProblem(bucket, fields[1], width, height, (sx, sy), (gx, gy), opt, lineno)


def read_scenario(
    path: str | os.PathLike[str], map_name: str | None = None, shape: tuple[int, ...] | None = None
) -> list[ScenarioProblem]:
    """Read and validate a Moving AI scenario file (``version 1``; fields tab- or space-separated).

    Parameters
    ----------
    path : path-like
        The ``.scen`` file (a regular file within the ``input_bytes`` limit).
    map_name : str, optional
        The map the problems will run on: every line must name it (compared by file name).
    shape : tuple of int, optional
        ``(height, width)`` of that map: every line's width and height must match.

    Returns
    -------
    list of ScenarioProblem
        In file order, each with its line number (at least one).

    Raises
    ------
    MapError
        With the line number: wrong field count, non-numeric fields, a negative, infinite or
        NaN optimal length, a start/goal outside the line's map, another map's name or size.
    LimitError
        More lines than the ``batch`` limit.
    """
    p = Path(path)
    if not p.exists():
        raise MapError(f"scenario file not found: {p}")
    lines = _read_text(p, "scenario file").splitlines()
    check_limit("batch", len(lines), f"scenario file {str(p)!r} ({len(lines)} lines)")
    out: list[ScenarioProblem] = []
    start = 0
    if lines and lines[0].split()[:1] == ["version"]:
        version = lines[0].split()[1:2]
        if version not in (["1"], ["1.0"]):
            raise MapError(f"{p}, line 1: unsupported scenario version {' '.join(version)!r}")
        start = 1
    for i in range(start, len(lines)):
        if lines[i].strip():
            out.append(_scenario_line(p, i + 1, lines[i], map_name, shape))
    if not out:
        raise MapError(f"{p}: scenario file has no problems")
    return out
