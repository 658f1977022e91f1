"""What every robot senses, in its own frame, computed for the whole troop at once (numpy).

Chain neighbours are always sensed; other robots only within the sensing range; the nearest
surface point of every obstacle; TARGET only when the segment to it crosses no obstacle disc
(robots do not occlude).

The cost grows with the troop, not with its square: the chain neighbours are looked up by
index, and the other robots in range are found through a uniform grid of cells one sensing
range wide, so only pairs in neighbouring cells are measured. Each pair that is measured gets
the same arithmetic as an all-pairs computation would give it (the same subtraction, hypot,
comparison and rotation, element by element), so the observations are the same bits whichever
robots the grid leaves out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

ALL_PAIRS_UP_TO = 48
"""Troops this small are measured all-pairs: the grid's dozens of numpy calls cost more than
the n x n arithmetic (the two give the same pairs, in the same order, with the same bits)."""

_CELL_MARGIN = 1.0 + 1e-6
"""Cells a little wider than the range: a pair within range, its coordinates each rounded
once when divided, is then never two cells apart."""

_MAX_CELLS = 1 << 62
"""A grid with more cells than this has keys that overflow int64 (robots a sensing range
apart spread over ~1e9 ranges on both axes): such a troop is measured all-pairs instead."""


@dataclass(frozen=True)
class Senses:
    """Per-robot sensing of one instant, every vector in the sensing robot's frame Sigma_i.

    ``to_previous[k]`` is R_k seen from R_{k+1} and ``to_next[k]`` is R_{k+1} seen from R_k
    (0-based rows, n - 1 of each); ``others[p]`` is robot ``other_ids[p]`` seen from robot
    ``other_rows[p]``, the pairs sorted by sensing robot, then by the robot seen;
    ``obstacles[i, k]`` is the nearest surface point of O_k from R_i (n x m x 2);
    ``target[i]`` (n x 2) is valid where ``target_visible[i]``.
    """

    to_previous: FloatArray
    to_next: FloatArray
    other_rows: IntArray
    other_ids: IntArray
    others: FloatArray
    obstacles: FloatArray
    target: FloatArray
    target_visible: BoolArray


def _to_local(vectors: FloatArray, cos_t: FloatArray, sin_t: FloatArray) -> FloatArray:
    """Rotate static-frame vectors ``vectors[i, ..., 2]`` by -theta_i (``cos_t``, ``sin_t``
    given per row of ``vectors``)."""
    c = cos_t.reshape((-1,) + (1,) * (vectors.ndim - 2))
    s = sin_t.reshape((-1,) + (1,) * (vectors.ndim - 2))
    x, y = vectors[..., 0], vectors[..., 1]
    return np.stack((c * x + s * y, -s * x + c * y), axis=-1)


def _all_pairs(n: int) -> tuple[IntArray, IntArray]:
    rows, cols = np.divmod(np.arange(n * n, dtype=np.int64), n)
    return rows, cols


def _grid_pairs(positions: FloatArray, range_m: float) -> tuple[IntArray, IntArray]:
    """Every (i, j) whose cells (about ``range_m`` wide) touch, i != j not excluded; robots at a
    non-finite position are in no cell (no finite distance reaches them)."""
    finite = np.flatnonzero(np.isfinite(positions).all(axis=1))
    if finite.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    cells = np.floor(positions[finite] / (range_m * _CELL_MARGIN))
    low = cells.min(axis=0) - 1.0
    span = cells.max(axis=0) - low + 2.0
    if float(span[0]) * float(span[1]) > _MAX_CELLS:
        rows, cols = _all_pairs(positions.shape[0])
        return rows, cols
    height = int(span[1])
    shifted = (cells - low).astype(np.int64)
    # the one-cell margin on every side keeps a neighbour's key inside its own column
    keys = shifted[:, 0] * height + shifted[:, 1]
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    members = finite[order]
    row_parts, col_parts = [], []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            wanted = keys + (dx * height + dy)
            first = np.searchsorted(sorted_keys, wanted, side="left")
            count = np.searchsorted(sorted_keys, wanted, side="right") - first
            rows = np.repeat(finite, count)
            # the k-th member of each run: its run's first index plus k
            runs = np.repeat(first - np.cumsum(count) + count, count)
            cols = members[runs + np.arange(rows.size)]
            row_parts.append(rows)
            col_parts.append(cols)
    return np.concatenate(row_parts), np.concatenate(col_parts)


def _others_in_range(
    positions: FloatArray, range_m: float
) -> tuple[IntArray, IntArray, FloatArray]:
    """(rows, ids, rel): each robot ``ids[p]`` within ``range_m`` of robot ``rows[p]``, not
    itself nor a chain neighbour, sorted by row then id, with ``rel[p]`` its static-frame
    offset from that row."""
    n = positions.shape[0]
    rows, cols = _all_pairs(n) if n <= ALL_PAIRS_UP_TO else _grid_pairs(positions, range_m)
    rel = positions[cols] - positions[rows]
    dist = np.hypot(rel[:, 0], rel[:, 1])
    keep = (dist <= range_m) & (np.abs(rows - cols) > 1)
    rows, cols, rel = rows[keep], cols[keep], rel[keep]
    order = np.lexsort((cols, rows))
    return rows[order], cols[order], rel[order]


def sense(
    positions: FloatArray,
    headings: FloatArray,
    target: FloatArray,
    obstacles: FloatArray,
    sensing_range_m: float,
) -> Senses:
    """positions (n x 2, m), headings (n, rad), target (2,), obstacles (m x 3: x, y, radius)."""
    n = positions.shape[0]
    cos_t, sin_t = np.cos(headings), np.sin(headings)

    other_rows, other_ids, other_rel = _others_in_range(positions, sensing_range_m)

    if obstacles.shape[0]:
        centres, radii = obstacles[:, :2], obstacles[:, 2]
        out = positions[:, None, :] - centres[None, :, :]
        out_len = np.maximum(np.hypot(out[..., 0], out[..., 1]), 1e-12)
        surface_rel = out * (radii[None, :, None] / out_len[..., None] - 1.0)

        to_target = target[None, :] - positions
        seg_len2 = np.maximum(np.sum(to_target**2, axis=1), 1e-12)
        along = (
            np.sum((centres[None, :, :] - positions[:, None, :]) * to_target[:, None, :], axis=2)
            / seg_len2[:, None]
        )
        along = np.clip(along, 0.0, 1.0)
        closest = positions[:, None, :] + along[..., None] * to_target[:, None, :]
        gap = np.hypot(closest[..., 0] - centres[None, :, 0], closest[..., 1] - centres[None, :, 1])
        visible = ~np.any(gap < radii[None, :], axis=1)
    else:
        surface_rel = np.zeros((n, 0, 2))
        visible = np.ones(n, dtype=bool)

    return Senses(
        to_previous=_to_local(positions[:-1] - positions[1:], cos_t[1:], sin_t[1:]),
        to_next=_to_local(positions[1:] - positions[:-1], cos_t[:-1], sin_t[:-1]),
        other_rows=other_rows,
        other_ids=other_ids,
        others=_to_local(other_rel, cos_t[other_rows], sin_t[other_rows]),
        obstacles=_to_local(surface_rel, cos_t, sin_t),
        target=_to_local(target[None, :] - positions, cos_t, sin_t),
        target_visible=visible,
    )
