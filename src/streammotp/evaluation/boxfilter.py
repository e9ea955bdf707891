"""The devkit's evaluation box filter (``filter_eval_boxes``), vectorised: range, points, bike racks.

Applied in this order to GT and predictions alike: xy distance to the sample's LIDAR_TOP ego pose
strictly below the class range; ``num_pts == 0`` removed (predictions default to -1, so they are
kept); bicycle / motorcycle boxes whose 3-D centre lies inside a GT bicycle-rack box removed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from streammotp.nusc.classes import TRACKING_CLASS_RANGE_M, TRACKING_CLASSES

CLASS_RANGE = np.array([TRACKING_CLASS_RANGE_M[c] for c in TRACKING_CLASSES], dtype=np.float64)
_RACK_FILTERED = np.array([c in ("bicycle", "motorcycle") for c in TRACKING_CLASSES])


def _rotation_matrix(q: np.ndarray) -> np.ndarray:
    """3x3 rotation of a [w, x, y, z] quaternion, normalised first (as pyquaternion does)."""
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


@dataclass
class BikeRacks:
    """Bicycle-rack boxes of one sample as the corner frames that ``points_in_box`` uses.

    ``origin`` [R, 3] is corner 0; ``axes`` [R, 3, 3] the edge vectors corner0->4 (length),
    corner0->1 (width), corner0->3 (height).
    """

    origin: np.ndarray
    axes: np.ndarray

    @classmethod
    def from_annotations(cls, anns: list[dict]) -> "BikeRacks":
        origins, axes = [], []
        for a in anns:
            w, length, h = (float(v) for v in a["size"])
            rot = _rotation_matrix(np.asarray(a["rotation"], dtype=np.float64))
            centre = np.asarray(a["translation"], dtype=np.float64)
            local = np.array([
                [length / 2, w / 2, h / 2],  # corner 0
                [length / 2, -w / 2, h / 2],  # corner 1
                [length / 2, w / 2, -h / 2],  # corner 3
                [-length / 2, w / 2, h / 2],  # corner 4
            ])
            c = local @ rot.T + centre
            origins.append(c[0])
            axes.append(np.stack([c[3] - c[0], c[1] - c[0], c[2] - c[0]]))
        return cls(np.array(origins).reshape(-1, 3), np.array(axes).reshape(-1, 3, 3))

    def __len__(self) -> int:
        return len(self.origin)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Whether each point [P, 3] lies inside any rack (closed box, as the devkit tests it); [P] bool."""
        if len(self) == 0 or len(points) == 0:
            return np.zeros(len(points), dtype=bool)
        v = points[None, :, :] - self.origin[:, None, :]  # [R, P, 3]
        proj = np.einsum("rkd,rpd->rpk", self.axes, v)  # [R, P, 3]
        lim = np.einsum("rkd,rkd->rk", self.axes, self.axes)[:, None, :]
        inside = np.all((proj >= 0) & (proj <= lim), axis=-1)
        return inside.any(axis=0)


def keep_mask(xyz: np.ndarray, cls: np.ndarray, num_pts: np.ndarray, ego_xyz: np.ndarray,
              racks: BikeRacks | None) -> np.ndarray:
    """Which boxes the evaluation keeps. xyz [n, 3], cls [n] class index, num_pts [n] (-1 = unknown), ego_xyz
    [3] (one sample) or [n, 3] (each box's sample: then ``racks`` must be None, no rack in any); [n] bool."""
    if len(xyz) == 0:
        return np.zeros(0, dtype=bool)
    dx = xyz[:, 0] - ego_xyz[..., 0]
    dy = xyz[:, 1] - ego_xyz[..., 1]
    keep = np.sqrt(dx ** 2 + dy ** 2) < CLASS_RANGE[cls]
    keep &= num_pts != 0
    check = keep & _RACK_FILTERED[cls]
    if racks is not None and len(racks) and check.any():
        idx = np.flatnonzero(check)
        keep[idx[racks.contains(xyz[idx])]] = False
    return keep
