"""Class names and colours of the synthetic street.

The 19 Cityscapes classes in trainId order (0 road .. 18 bicycle; 255 ignore), and for each the
*surface colour* the generator paints it with. The colours are chosen so that their
chromaticities ``rgb / (r + g + b)`` are far apart (at least 0.05): shading and texture only
scale a pixel's brightness, so the small ONNX model of :mod:`vlrc_eval.synth.model` can name the
class of a pixel from its chromaticity alone. The model recognises these colours, not language.
"""
from __future__ import annotations

import colorsys

import numpy as np

from ..cityscapes import CLASSES as CITYSCAPES_CLASSES
from ..cityscapes import IGNORE, NUM_CLASSES as N_CLASSES
from ..cityscapes import PALETTE

__all__ = ["ALBEDO_VALUE", "CITYSCAPES_CLASSES", "CITYSCAPES_PALETTE", "ID", "IGNORE",
           "N_CLASSES", "chromaticities", "surface_colours"]

ID = {name: i for i, name in enumerate(CITYSCAPES_CLASSES)}

# (hue in degrees, saturation) per trainId; value is ALBEDO_VALUE for every class.
_HUE_SAT = ((290, .22), (320, .55), (28, .40), (225, .30), (350, .30), (60, .22), (38, .90),
            (56, .95), (88, .75), (135, .45), (205, .50), (350, .85), (14, .95), (240, .80),
            (190, .90), (165, .80), (268, .70), (305, .90), (112, .95))
ALBEDO_VALUE = 0.88


def surface_colours() -> np.ndarray:
    """(19, 3) float64 RGB in [0, 1] that the generator paints each trainId with (before
    shading and texture, which scale all three channels by one factor)."""
    return np.array([colorsys.hsv_to_rgb(h / 360.0, s, ALBEDO_VALUE) for h, s in _HUE_SAT])


def chromaticities() -> np.ndarray:
    """(19, 3) float64 ``rgb / (r + g + b)`` of :func:`surface_colours` (rows sum to 1)."""
    c = surface_colours()
    return c / c.sum(axis=1, keepdims=True)


# The Cityscapes display palette (trainId order), for label pictures and coloured clouds.
CITYSCAPES_PALETTE = np.array(PALETTE, dtype=np.uint8)
