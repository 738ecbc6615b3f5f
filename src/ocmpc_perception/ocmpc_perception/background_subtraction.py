"""Objects = what differs from the empty-table reference image (appendix A's background
subtraction).
"""

from __future__ import annotations

import cv2
import numpy as np


def foreground_mask(
    rgb: np.ndarray, reference: np.ndarray, threshold: int = 40, open_px: int = 1
) -> np.ndarray:
    """Boolean (H, W) mask of pixels whose largest channel difference to `reference` exceeds
    `threshold`, cleaned by a morphological opening of radius `open_px` (0: none).
    """
    if rgb.shape != reference.shape:
        raise ValueError(f"image {rgb.shape} and reference {reference.shape} differ in shape")
    diff = np.abs(rgb.astype(np.int16) - reference.astype(np.int16)).max(axis=2)
    mask = (diff > threshold).astype(np.uint8)
    if open_px > 0:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * open_px + 1, 2 * open_px + 1))
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
    return mask.astype(bool)
