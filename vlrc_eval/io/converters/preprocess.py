"""How a model's preprocessing cut its input grid from the original image, and its inverse.

A model sees the original image (W0, H0) resized to (W1, H1) and then cropped (or padded) to
its grid (Wg, Hg). In docs/design.md section 2's ``meta.json`` terms that is ``crop = [x0, y0, w,
h]``
in the original image's pixel-corner coordinates (fractional, and outside the image for
padding) followed by ``resize = [Wg, Hg]``; with pixel centres at integers (docs/design.md section
1)
an original pixel (u0, v0) sits on the grid at::

    ug = (u0 - x0 + 0.5) * Wg / w - 0.5,    vg = (v0 - y0 + 0.5) * Hg / h - 0.5

Recipes (each restated from the model's own code, docs/convert.md cites the lines):
- ``vggt-crop``: VGGT ``load_and_preprocess_images(mode="crop")``: width to 518, height
  ``round(H0 * 518 / W0 / 14) * 14``, then rows ``(h - 518) // 2 ..`` kept when taller.
- ``vggt-pad``: ``mode="pad"``: the longer side to 518, the other rounded to a multiple of 14,
  padded to 518 x 518 (``pad // 2`` before).
- ``dust3r-512``: DUSt3R / MASt3R / MonST3R / CUT3R ``load_images(size=512)``: the long side to
  512 (``round``), then a centred crop to multiples of 16 (``((2 * c) // 16) * 8`` half sizes;
  a square image is cut to 4:3).
- ``dust3r-224``: ``load_images(size=224)``: the short side to 224, centred square crop.
- ``none``: the grid is the whole image resized (docs/design.md section 2's default).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import ConfigError, ConventionError

RECIPES = ("vggt-crop", "vggt-pad", "dust3r-512", "dust3r-224", "none")


@dataclass(frozen=True)
class Preprocess:
    """The grid of a model relative to the original image.

    image_size: (W0, H0) of the original image, pixels.
    crop: (x0, y0, w, h) in original pixel-corner coordinates (floats; may leave the image).
    grid_size: (Wg, Hg) of the model's grid (the depth maps and K of the converted output).
    recipe: the recipe's name.
    """

    image_size: tuple[int, int]
    crop: tuple[float, float, float, float]
    grid_size: tuple[int, int]
    recipe: str

    def meta(self) -> dict:
        """docs/design.md section 2 ``meta.json`` content."""
        return {"crop": [float(c) for c in self.crop], "resize": [int(s) for s in self.grid_size]}

    def scale(self) -> tuple[float, float]:
        """(sx, sy): grid pixels per original pixel."""
        return self.grid_size[0] / self.crop[2], self.grid_size[1] / self.crop[3]

    def original_to_grid(self, u0: np.ndarray, v0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grid coordinates of original pixels. u0, v0: (...) float, original pixels."""
        sx, sy = self.scale()
        return ((np.asarray(u0, dtype=np.float64) - self.crop[0] + 0.5) * sx - 0.5,
                (np.asarray(v0, dtype=np.float64) - self.crop[1] + 0.5) * sy - 0.5)

    def intrinsics_to_original(self, K_grid: np.ndarray) -> np.ndarray:
        """K for the original image from K for the grid.

        K_grid: (..., 3, 3) float64, pixels of the grid. Returns (..., 3, 3) float64, pixels of
        the original image: ``fx0 = fx / sx``, ``cx0 = (cx + 0.5) / sx - 0.5 + x0``.
        """
        sx, sy = self.scale()
        K = np.array(K_grid, dtype=np.float64, copy=True)
        K[..., 0, :] = K_grid[..., 0, :] / sx
        K[..., 1, :] = K_grid[..., 1, :] / sy
        K[..., 0, 2] = (K_grid[..., 0, 2] + 0.5) / sx - 0.5 + self.crop[0]
        K[..., 1, 2] = (K_grid[..., 1, 2] + 0.5) / sy - 0.5 + self.crop[1]
        return K


def _resized_and_box(recipe: str, W0: int, H0: int) -> tuple[tuple[int, int], tuple[float, ...]]:
    """((W1, H1), (left, top, right, bottom)) of a recipe, box in resized pixel corners."""
    if recipe == "vggt-crop":
        W1, H1 = 518, round(H0 * (518 / W0) / 14) * 14
        top = (H1 - 518) // 2 if H1 > 518 else 0
        return (W1, H1), (0, top, W1, top + min(H1, 518))
    if recipe == "vggt-pad":
        if W0 >= H0:
            W1, H1 = 518, round(H0 * (518 / W0) / 14) * 14
        else:
            W1, H1 = round(W0 * (518 / H0) / 14) * 14, 518
        left, top = (518 - W1) // 2, (518 - H1) // 2
        return (W1, H1), (-left, -top, 518 - left, 518 - top)
    if recipe in ("dust3r-512", "dust3r-224"):
        size = 512 if recipe == "dust3r-512" else 224
        long_edge = size if size == 512 else round(size * max(W0 / H0, H0 / W0))
        S = max(W0, H0)
        W1, H1 = (int(round(x * long_edge / S)) for x in (W0, H0))
        cx, cy = W1 // 2, H1 // 2
        if size == 224:
            half = min(cx, cy)
            return (W1, H1), (cx - half, cy - half, cx + half, cy + half)
        halfw, halfh = ((2 * cx) // 16) * 8, ((2 * cy) // 16) * 8
        if W1 == H1:
            halfh = 3 * halfw / 4
        return (W1, H1), (cx - halfw, cy - halfh, cx + halfw, cy + halfh)
    raise ConfigError(where="--preprocess", expected=f"one of {', '.join(RECIPES)}",
                      found=repr(recipe), fix="pick the preprocessing the model ran")


def preprocess_for(recipe: str, image_size: tuple[int, int],
                   grid_size: tuple[int, int] | None = None, source=None) -> Preprocess:
    """The Preprocess of ``recipe`` on an original image of ``image_size`` (W0, H0).

    grid_size: (Wg, Hg) of the converted depth; checked against the recipe (``none`` takes it
    as given). Raises ConventionError when they disagree (wrong --image-size / --preprocess).
    source: the converted files (named in that error), when known.
    """
    W0, H0 = (int(x) for x in image_size)
    if W0 <= 0 or H0 <= 0:
        raise ConfigError(where="--image-size", expected="W x H in pixels, both positive",
                          found=f"{W0}x{H0}", fix="give the original image size, e.g. 1242x375")
    if recipe == "none":
        if grid_size is None:
            raise ConfigError(where="--preprocess none", expected="the depth grid size",
                              found="none", fix="internal: pass grid_size")
        return Preprocess((W0, H0), (0.0, 0.0, float(W0), float(H0)),
                          (int(grid_size[0]), int(grid_size[1])), "none")
    (W1, H1), (left, top, right, bottom) = _resized_and_box(recipe, W0, H0)
    grid = (int(round(right - left)), int(round(bottom - top)))
    if grid_size is not None and tuple(int(g) for g in grid_size) != grid:
        raise ConventionError(where="--image-size/--preprocess",
                              expected=f"a {grid[0]}x{grid[1]} grid ({recipe} of a {W0}x{H0} "
                              "image)", found=f"depth maps of {grid_size[0]}x{grid_size[1]}"
                              + (f" in {source}" if source is not None else ""),
                              fix="give the size of the images the model was fed and the "
                              "preprocessing it ran (docs/convert.md)")
    crop = (left * W0 / W1, top * H0 / H1, (right - left) * W0 / W1, (bottom - top) * H0 / H1)
    return Preprocess((W0, H0), tuple(float(c) for c in crop), grid, recipe)


def depth_to_original(depth_grid: np.ndarray, pre: Preprocess) -> np.ndarray:
    """Resample a grid depth map onto the original image.

    depth_grid: (Hg, Wg) float32, z-depth on the model grid; <= 0, NaN, inf invalid.
    Returns (H0, W0) float32: bilinear (half-pixel centres, border replicated, docs/design.md
    section 1) where the four neighbours are valid; 0 where any is invalid or where the pixel
    lies outside the part of the image the model saw (a crop's cut rows, say).
    """
    import cv2

    depth_grid = np.asarray(depth_grid, dtype=np.float32)
    W0, H0 = pre.image_size
    Wg, Hg = pre.grid_size
    ug, vg = pre.original_to_grid(np.arange(W0), np.arange(H0))
    map_x = np.broadcast_to(ug[None, :], (H0, W0)).astype(np.float32)
    map_y = np.broadcast_to(vg[:, None], (H0, W0)).astype(np.float32)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(depth_grid) & (depth_grid > 0)
    filled = np.where(valid, depth_grid, 0.0).astype(np.float32)
    out = cv2.remap(filled, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    weight = cv2.remap(valid.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_REPLICATE)
    inside = ((map_x >= -0.5) & (map_x <= Wg - 0.5) & (map_y >= -0.5) & (map_y <= Hg - 0.5))
    keep = inside & (weight > 1.0 - 1e-4)
    return np.where(keep, out, 0.0).astype(np.float32)
