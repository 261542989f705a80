"""The map of the shipped ``office`` scenario, drawn from its plan: ``office.pgm`` and ``.yaml``.

The committed files are this module's output (``python -m toolbox.scenarios.office_map``
writes them beside it; a test checks they are what it draws). The plan, in cells of
0.05 m from the map's lower-left corner at (0, 0), 12 m × 8 m: walls two cells (0.10 m)
thick; a corridor 1.40 m wide from wall to wall across the whole width (y from 3.50 to
4.90 m); three rooms south of it and two north, each with one door onto the corridor, 0.8
to 1.0 m wide.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

#: Cell size [m].
RESOLUTION = 0.05
#: Cells across and up: 12 m × 8 m.
WIDTH, HEIGHT = 240, 160
#: Wall thickness [cells].
WALL = 2
#: The corridor's walls: the south one's cells up to y = 3.50 m, the north one's from 4.90 m.
SOUTH_WALL, NORTH_WALL = 68, 98
#: Doors ``(wall, first free cell, last free cell + 1)`` in cells along x: widths 0.90, 0.80,
#: 1.00 m to the south rooms, 0.90 and 1.00 m to the north ones.
DOORS = (
    ("south", 30, 48),
    ("south", 112, 128),
    ("south", 190, 210),
    ("north", 50, 68),
    ("north", 180, 200),
)
#: Walls between rooms ``(side, first cell along x)``: south rooms split at x = 4 and 8 m,
#: north rooms at x = 6 m.
DIVIDERS = (("south", 80), ("south", 160), ("north", 120))


def office_cells() -> NDArray[np.bool_]:
    """The solid cells of the office, ``(HEIGHT, WIDTH)``, row 0 at the map's bottom.

    Returns
    -------
    ndarray of bool
        True where a wall is.

    Examples
    --------
    >>> cells = office_cells()
    >>> cells.shape, bool(cells[0, 0]), bool(cells[80, 120])  # a corner; the corridor
    ((160, 240), True, False)
    """
    solid = np.zeros((HEIGHT, WIDTH), dtype=bool)
    solid[:WALL], solid[-WALL:], solid[:, :WALL], solid[:, -WALL:] = True, True, True, True
    rows = {
        "south": slice(SOUTH_WALL, SOUTH_WALL + WALL),
        "north": slice(NORTH_WALL, NORTH_WALL + WALL),
    }
    for side in rows:
        solid[rows[side], :] = True
    for side, lo, hi in DOORS:
        solid[rows[side], lo:hi] = False
    for side, x in DIVIDERS:
        ys = slice(0, SOUTH_WALL) if side == "south" else slice(NORTH_WALL, HEIGHT)
        solid[ys, x : x + WALL] = True
    return solid


def office_pgm() -> bytes:
    """The map's image: a binary PGM, black walls on white, its first row the map's top.

    Returns
    -------
    bytes
        The P5 file's contents.
    """
    pixels = np.where(office_cells()[::-1], 0, 255).astype(np.uint8)
    return f"P5\n{WIDTH} {HEIGHT}\n255\n".encode() + pixels.tobytes()


#: The map_server YAML of the map.
OFFICE_YAML = f"""image: office.pgm
resolution: {RESOLUTION}
origin: [0.0, 0.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
"""


def write(folder: Path) -> None:
    """Write ``office.pgm`` and ``office.yaml`` into ``folder``.

    Parameters
    ----------
    folder : Path
        Where to write them.
    """
    (folder / "office.pgm").write_bytes(office_pgm())
    (folder / "office.yaml").write_text(OFFICE_YAML, encoding="utf-8")


if __name__ == "__main__":  # pragma: no cover
    write(Path(__file__).parent)
