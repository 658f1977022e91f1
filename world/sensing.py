"""What every robot senses, in its own frame, computed for the whole troop at once (numpy).

Chain neighbours are always sensed; other robots only within the sensing range; the nearest
surface point of every obstacle; TARGET only when the segment to it crosses no obstacle disc
(robots do not occlude).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True)
class Senses:
    """Per-robot sensing of one instant; ``to_local[i]`` rotates static vectors into Sigma_i.

    Arrays: ``robots[i, j]`` = R_j seen from R_i (n x n x 2); ``others_mask[i, j]``: R_j is in
    R_i's M_i; ``obstacles[i, k]`` = nearest surface point of O_k from R_i (n x m x 2);
    ``target[i]`` (n x 2) valid where ``target_visible[i]``.
    """

    robots: FloatArray
    others_mask: BoolArray
    obstacles: FloatArray
    target: FloatArray
    target_visible: BoolArray


def _to_local(vectors: FloatArray, cos_t: FloatArray, sin_t: FloatArray) -> FloatArray:
    """Rotate static-frame vectors ``vectors[i, ..., 2]`` by -theta_i."""
    c = cos_t.reshape((-1,) + (1,) * (vectors.ndim - 2))
    s = sin_t.reshape((-1,) + (1,) * (vectors.ndim - 2))
    x, y = vectors[..., 0], vectors[..., 1]
    return np.stack((c * x + s * y, -s * x + c * y), axis=-1)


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

    rel = positions[None, :, :] - positions[:, None, :]
    dist = np.hypot(rel[..., 0], rel[..., 1])
    index = np.arange(n)
    chain = np.abs(index[:, None] - index[None, :]) == 1
    others_mask = (dist <= sensing_range_m) & ~chain & (index[:, None] != index[None, :])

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
        robots=_to_local(rel, cos_t, sin_t),
        others_mask=others_mask,
        obstacles=_to_local(surface_rel, cos_t, sin_t),
        target=_to_local(target[None, :] - positions, cos_t, sin_t),
        target_visible=visible,
    )
