"""The 19 Cityscapes evaluation classes (trainIds 0..18; 255 = ignore) and their palette.

Leaf module: stdlib only. Names and colours as in cityscapesScripts ``helpers/labels.py``.
"""
from __future__ import annotations

CLASSES: tuple[str, ...] = (
    "road", "sidewalk", "building", "wall", "fence", "pole", "traffic light", "traffic sign",
    "vegetation", "terrain", "sky", "person", "rider", "car", "truck", "bus", "train",
    "motorcycle", "bicycle")

# (r, g, b) uint8 per trainId
PALETTE: tuple[tuple[int, int, int], ...] = (
    (128, 64, 128), (244, 35, 232), (70, 70, 70), (102, 102, 156), (190, 153, 153),
    (153, 153, 153), (250, 170, 30), (220, 220, 0), (107, 142, 35), (152, 251, 152),
    (70, 130, 180), (220, 20, 60), (255, 0, 0), (0, 0, 142), (0, 0, 70), (0, 60, 100),
    (0, 80, 100), (0, 0, 230), (119, 11, 32))

IGNORE = 255
NUM_CLASSES = len(CLASSES)
DEFAULT_PROMPT = "a photo of a [CLASS]."
