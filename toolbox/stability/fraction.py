"""The share of a gain box where an indicator holds, integrated line by line.

Along one gain the indicator's boundary is located by bisection, so each line's share is exact
to rounding; the lines sit on a midpoint grid over the other gains, refined until the estimate
holds three significant digits (:func:`box_fraction`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["FractionEstimate", "Indicator", "box_fraction"]

Array = NDArray[np.float64]

#: ``indicator({axis: array}) -> bool array`` of the same shape, as :func:`box_fraction` takes.
Indicator = Callable[[dict[str, Array]], NDArray[np.bool_]]


@dataclass(frozen=True)
class FractionEstimate:
    """Share of a box's volume where an indicator holds, with its error estimate.

    Attributes
    ----------
    value : float
        The estimate on the finest grid.
    error : float
        ``|value - value on the grid half as fine|``, a conservative estimate of the error
        (the midpoint rule's error falls about fourfold per halving).
    outer : int
        Midpoints per outer axis of the finest grid.
    line_points : int
        Points per line before the boundary is bisected.
    line : str
        The axis along which the boundary is located exactly.
    converged : bool
        Whether ``error`` is below half a unit of the third significant digit.
    history : tuple of (int, float)
        ``(outer, value)`` of every refinement.
    """

    value: float
    error: float
    outer: int
    line_points: int
    line: str
    converged: bool
    history: tuple[tuple[int, float], ...] = ()

    def as_dict(self) -> dict[str, Any]:
        """Numbers for a report.

        Returns
        -------
        dict
            The estimate, its error estimate, the finest grid and whether it converged.
        """
        return {
            "value": self.value,
            "error_estimate": self.error,
            "outer_midpoints_per_axis": self.outer,
            "line_points": self.line_points,
            "line_axis": self.line,
            "converged_3_digits": self.converged,
        }


def _three_digits(value: float, error: float) -> bool:
    if value == 0.0:
        return error == 0.0
    return error < 0.5 * 10.0 ** (math.floor(math.log10(abs(value))) - 2)


def _check_box(box: Mapping[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
    out = {}
    for name, (lo, hi) in box.items():
        if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
            raise ValueError(f"box[{name!r}] must be a finite interval lo < hi, got {(lo, hi)!r}")
        out[name] = (float(lo), float(hi))
    if not out:
        raise ValueError("box must name at least one axis")
    return out


def _line_lengths(
    indicator: Indicator,
    flat: dict[str, Array],
    line: str,
    t: Array,
    bisections: int,
) -> tuple[Array, int]:
    """Length along ``line`` where the indicator holds, for each line (other axes ``flat``)."""
    n_lines = next(iter(flat.values())).size
    m = t.size
    pts = {a: np.repeat(v[:, None], m, axis=1) for a, v in flat.items()}
    pts[line] = np.broadcast_to(t, (n_lines, m)).copy()
    flags = np.asarray(indicator(pts), dtype=bool).reshape(n_lines, m)
    left, right = flags[:, :-1], flags[:, 1:]
    length = np.sum(left & right, axis=1) * (t[1] - t[0])
    li, sj = np.nonzero(left != right)
    if li.size:
        a_t, b_t = t[sj].copy(), t[sj + 1].copy()
        left_flag = left[li, sj]
        others = {a: v[li] for a, v in flat.items()}
        for _ in range(bisections):
            mid = 0.5 * (a_t + b_t)
            same = np.asarray(indicator({**others, line: mid}), dtype=bool) == left_flag
            a_t = np.where(same, mid, a_t)
            b_t = np.where(same, b_t, mid)
        cross = 0.5 * (a_t + b_t)
        part = np.where(left_flag, cross - t[sj], t[sj + 1] - cross)
        np.add.at(length, li, part)
    return np.asarray(length), int(li.size)


def _line_fraction(
    indicator: Indicator,
    box: dict[str, tuple[float, float]],
    line: str,
    outer: int,
    line_points: int,
    bisections: int,
    chunk: int = 1 << 15,
) -> float:
    axes = [a for a in box if a != line]
    grids = []
    for a in axes:
        lo, hi = box[a]
        grids.append(lo + (np.arange(outer) + 0.5) * (hi - lo) / outer)
    mesh = np.meshgrid(*grids, indexing="ij")
    flat = {a: g.reshape(-1) for a, g in zip(axes, mesh, strict=True)}
    n_lines = next(iter(flat.values())).size
    lo, hi = box[line]
    t = np.linspace(lo, hi, line_points)
    total = 0.0
    flips = 0
    for start in range(0, n_lines, chunk):
        part = {a: v[start : start + chunk] for a, v in flat.items()}
        lengths, crossings = _line_lengths(indicator, part, line, t, bisections)
        total += float(np.sum(lengths))
        flips += crossings
    value = total / n_lines / (hi - lo)
    if flips == 0 and 0.0 < value < 1.0:
        # Every line is wholly in or out: the boundary runs along the line axis and the
        # estimate would be a plain count of grid cells (quantised, with a meaningless
        # error estimate). Refuse rather than report it.
        raise ValueError(
            f"line={line!r}: no line crosses the boundary; choose the axis along which the "
            "indicator changes"
        )
    return value


def box_fraction(
    indicator: Indicator,
    box: Mapping[str, tuple[float, float]],
    *,
    line: str,
    outer: int = 16,
    line_points: int = 17,
    max_points: int = 2**18,
    bisections: int = 40,
) -> FractionEstimate:
    """Share of a box's volume where ``indicator`` holds, to three significant digits.

    Along the ``line`` axis, the indicator is evaluated at ``line_points`` points and every
    change of value is bisected ``bisections`` times, so each line's share is exact up to
    features narrower than the line spacing. Over the other axes the lines sit at the
    midpoints of a regular grid, refined twofold until two successive estimates agree to half
    a unit of the third significant digit, or the grid would exceed ``max_points`` lines.

    Parameters
    ----------
    indicator : callable
        ``indicator({axis: array}) -> bool array`` of the same shape.
    box : mapping of str to (float, float)
        The axes and their ranges.
    line : str
        The axis along which boundaries are bisected.
    outer, line_points : int
        Starting resolution.
    max_points : int
        Largest number of lines (outer grid points) tried.
    bisections : int
        Bisection steps per boundary crossing.

    Returns
    -------
    FractionEstimate
        The share, its error estimate, whether it converged, and every refinement's value.

    Examples
    --------
    >>> est = box_fraction(lambda p: p["y"] > p["x"] ** 2, {"x": (0, 1), "y": (0, 1)}, line="y")
    >>> round(est.value, 4), est.converged  # 1 - 1/3
    (0.6667, True)
    """
    b = _check_box(box)
    if line not in b:
        raise ValueError(f"line must be one of the box axes {', '.join(b)}, got {line!r}")
    if len(b) == 1:
        lo, hi = b[line]
        t = np.linspace(lo, hi, line_points * 64)
        lengths, _ = _line_lengths(indicator, {"_": np.zeros(1)}, line, t, bisections)
        v = float(lengths[0]) / (hi - lo)
        return FractionEstimate(v, 0.0, 1, line_points * 64, line, True, ((1, v),))
    history: list[tuple[int, float]] = []
    n, m = outer, line_points
    prev = _line_fraction(indicator, b, line, n, m, bisections)
    history.append((n, prev))
    while True:
        n = 2 * n
        cur = _line_fraction(indicator, b, line, n, m, bisections)
        history.append((n, cur))
        err = abs(cur - prev)
        # At least three grids: two coarse grids can both miss a thin region and agree on 0.
        done = len(history) >= 3 and _three_digits(cur, err)
        if done or (2 * n) ** (len(b) - 1) > max_points:
            return FractionEstimate(cur, err, n, m, line, done, tuple(history))
        prev = cur
