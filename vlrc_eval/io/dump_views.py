"""One prediction dump's frames as the lifting reads them (docs/design.md section 5 step 1).

``DumpViews``: a dump's counts checked once, its depth grid mapped onto the dataset's image
(meta.json crop / resize, as every command), and per frame a ``ViewGeometry`` of its depth, K
and ``T_world_cam`` (a non-rigid pose is a ConventionError naming the dump).
"""
from __future__ import annotations

import numpy as np

from ..errors import ConventionError
from ..geometry.lifting import ViewGeometry
from ..geometry.transforms import ROTATION_TOL, rotation_defect


class DumpViews:
    """dump: a ``PredictionDump``; image_hw: (H, W) of the dataset's images the dump's grid
    maps onto."""

    def __init__(self, dump, image_hw: tuple[int, int]):
        self.dump, self.image_hw = dump, tuple(image_hw)
        dump.check_counts()
        self.depth_hw = dump.depth_shape
        self.to_depth = dump.grid_map(self.image_hw)
        self.poses = dump.poses
        self.K = dump.intrinsics

    def entry(self, frame: int) -> int:
        """The dump's index of dataset frame ``frame``."""
        return self.dump.index_of(frame)

    def view(self, frame: int, with_depth: bool) -> ViewGeometry:
        """Frame ``frame``'s geometry: T_world_cam (4, 4) float64, K (3, 3) of the depth grid,
        and its (h, w) float32 depth in metres when ``with_depth``."""
        i = self.entry(frame)
        T = self.poses[i]
        defect = rotation_defect(T[:3, :3])
        if not defect <= ROTATION_TOL or not np.allclose(T[3], [0, 0, 0, 1]):
            raise ConventionError(where=self.dump.path, expected=f"a rigid camera-to-world pose "
                                  f"for frame {frame} (max |R^T R - I| <= {ROTATION_TOL:g}, "
                                  "det +1)", found="a non-rotation or a non-SE(3) matrix"
                                  + (f" (max |R^T R - I| = {defect:.2g})"
                                     if np.isfinite(defect) else ""),
                                  fix="write T_world_cam as [R t; 0 0 0 1]")
        depth = self.dump.checked_depth(i) if with_depth else None
        return ViewGeometry(T_world_cam=T, K=self.K[i], depth=depth, image_hw=self.image_hw,
                            to_depth=self.to_depth)
