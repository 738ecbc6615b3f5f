"""Classical segmentation of table-top objects into centres, and goal <-> scene matching by
appearance.

Three ways to tell object pixels from table pixels, chosen by `SegmentationConfig.method`:
- "saturation": objects are coloured, the table is grey (needs nothing; works on goal images too);
- "reference": what differs from an image of the empty table (appendix A's background subtraction);
- "depth": what stands more than `height_min_m` above the table plane (needs depth + extrinsics);
- "learned": a trained U-Net's mask (the paper's real-robot path; see unet_segmenter).
The mask is cleaned (opening), split into connected components, and components that hold two
clearly different hues (touching objects of distinct colours) are split again. With depth, a
component reaching higher than `height_max_m` above the table is the robot (an arm, a hand, a
finger seen with its hand), never an object, whatever the method. Each object's centre
is its mask centroid (the paper's labels); with depth it is also lifted to 3D in `base`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import cv2
import numpy as np

from ocmpc_core.camera_model import CameraModel

METHODS = ("saturation", "reference", "depth", "learned")


@dataclass(frozen=True)
class SegmentationConfig:
    method: str = "saturation"
    saturation_min: int = 80  # HSV saturation (0-255) above which a pixel is "coloured"
    reference_threshold: int = 40  # largest channel difference to the empty-table image
    height_min_m: float = 0.01
    # with depth: a component with a few pixels this high is the robot, not an object (the cell's
    # objects are 3.5 cm tall; 0 disables)
    height_max_m: float = 0.1
    min_area_px: int = 15  # smaller components are noise (an object at 128 px covers ~100-400 px)
    open_px: int = 1
    split_hues: bool = True
    assumed_height_m: float = 0.035  # for centres without depth: the plane the centre lies on

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"segmentation method must be one of {METHODS}, got '{self.method}'")


@dataclass(frozen=True)
class Detection:
    pixel: np.ndarray  # (u, v) mask centroid
    point: (
        np.ndarray
    )  # (3,) centre in `base` (from depth, else on the assumed-height plane); NaN if unknown
    area_px: int
    colour: np.ndarray  # mean RGB of the object's pixels
    hue: float  # circular mean hue, OpenCV scale [0, 180)


def object_mask(
    rgb: np.ndarray,
    config: SegmentationConfig,
    depth: np.ndarray | None = None,
    camera: CameraModel | None = None,
    reference: np.ndarray | None = None,
    table_z: float = 0.0,
    learned=None,
) -> np.ndarray:
    """Boolean (H, W) mask of object pixels; raises ValueError if the chosen method lacks its
    input.
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {rgb.shape} {rgb.dtype}")
    if config.method == "saturation":
        mask = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)[..., 1] > config.saturation_min
    elif config.method == "learned":
        if learned is None:
            raise ValueError("method 'learned' needs a segmentation model")
        mask = learned.mask(rgb)
    elif config.method == "reference":
        if reference is None or reference.shape != rgb.shape:
            raise ValueError(
                "method 'reference' needs an empty-table image of the same size as the frame"
            )
        mask = (
            np.abs(rgb.astype(np.int16) - reference.astype(np.int16)).max(axis=2)
            > config.reference_threshold
        )
    else:
        if depth is None or camera is None or depth.shape != rgb.shape[:2]:
            raise ValueError(
                "method 'depth' needs a depth image of the frame's size and the camera model"
            )
        mask = _fill_invalid(height_above_table(depth, camera, table_z), config.height_min_m)
    if config.open_px > 0:
        k = cv2.getStructuringElement(
            cv2.MORPH_ELLIPSE, (2 * config.open_px + 1, 2 * config.open_px + 1)
        )
        mask = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, k).astype(bool)
    return mask


def _fill_invalid(height: np.ndarray, threshold: float) -> np.ndarray:
    """height > threshold, where pixels without a depth reading (NaN: REP 117's 0 / NaN / inf) take
    the majority label of the valid pixels around them (3x3), so dropouts neither punch holes in
    objects nor grow them.
    """
    valid = np.isfinite(height)
    above = np.where(valid, height, -np.inf) > threshold
    if valid.all():
        return above
    k = np.ones((3, 3), np.float32)
    n_above = cv2.filter2D(above.astype(np.float32), -1, k, borderType=cv2.BORDER_CONSTANT)
    n_valid = cv2.filter2D(valid.astype(np.float32), -1, k, borderType=cv2.BORDER_CONSTANT)
    return np.where(valid, above, 2 * n_above > n_valid)


def height_above_table(depth: np.ndarray, camera: CameraModel, table_z: float) -> np.ndarray:
    """Per-pixel height (m) of what the camera sees above the plane z = table_z; NaN where depth is
    invalid.

    z_base = (row 3 of R K^-1 [u, v, 1]) * depth + t_z: one multiply-add per pixel.
    """
    h, w = depth.shape
    row = camera.T_base_camera[2, :3] @ np.linalg.inv(camera.K)  # (3,)
    u = np.arange(w, dtype=np.float32)[None, :]
    v = np.arange(h, dtype=np.float32)[:, None]
    slope = (row[0] * u + row[1] * v + row[2]).astype(np.float32)
    d = np.where(np.isfinite(depth) & (depth > 0), depth, np.nan).astype(np.float32)
    return slope * d + np.float32(camera.T_base_camera[2, 3] - table_z)


def _hue_clusters(hues: np.ndarray, min_count: int) -> list[float]:
    """Centres of the well-populated hue clusters (10-degree bins merged when adjacent,
    circularly).
    """
    counts = np.bincount((hues // 10).astype(int) % 18, minlength=18)
    full = counts >= max(3, min_count // 3)
    if full.all():
        return []
    start = int(np.argmin(full))  # begin the circular scan on an empty bin
    clusters, current = [], []
    for i in range(start, start + 18):
        b = i % 18
        if full[b]:
            current.append(b)
        elif current:
            clusters.append(current)
            current = []
    if current:
        clusters.append(current)
    centres = []
    for bins in clusters:
        if counts[bins].sum() >= min_count:
            weights = counts[bins].astype(float)
            centres.append(float(np.average([b * 10 + 5 for b in bins], weights=weights)))
    return centres


def _circular_hue(hues: np.ndarray) -> float:
    angle = hues.astype(float) * (2 * np.pi / 180)
    return float(np.degrees(np.arctan2(np.sin(angle).mean(), np.cos(angle).mean())) / 2 % 180)


def detect_objects(
    rgb: np.ndarray,
    config: SegmentationConfig,
    depth: np.ndarray | None = None,
    camera: CameraModel | None = None,
    reference: np.ndarray | None = None,
    table_z: float = 0.0,
    learned=None,
) -> list[Detection]:
    """Objects in a frame, sorted left to right (by centroid u). `learned`: a UNetSegmenter."""
    mask = object_mask(rgb, config, depth, camera, reference, table_z, learned)
    n, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    hue = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)[..., 0]
    regions: list[np.ndarray] = []
    for k in range(1, n):
        region = labels == k
        if region.sum() < config.min_area_px:
            continue
        centres = _hue_clusters(hue[region], config.min_area_px) if config.split_hues else []
        if len(centres) >= 2:  # touching objects of different colours: split by nearest hue
            h = hue[region].astype(float)
            dist = np.abs(((h[:, None] - np.array(centres)[None]) + 90) % 180 - 90)
            owner = np.argmin(dist, axis=1)
            coords = np.argwhere(region)
            for c in range(len(centres)):
                part = np.zeros_like(region)
                part[tuple(coords[owner == c].T)] = True
                if part.sum() >= config.min_area_px:
                    regions.append(part)
        else:
            regions.append(region)
    if depth is not None and camera is not None and config.height_max_m > 0:
        height = height_above_table(depth, camera, table_z)
        regions = [r for r in regions if (height[r] > config.height_max_m).sum() < 3]
    detections = []
    for region in regions:
        vs, us = np.nonzero(region)
        pixel = np.array([us.mean(), vs.mean()])
        point = np.full(3, np.nan)
        if camera is not None:
            if depth is not None:
                d = depth[region]
                d = d[np.isfinite(d) & (d > 0)]
                if len(d):
                    point = camera.pixel_depth_to_base(pixel, [np.median(d)])[0]
            if not np.isfinite(point).all():
                point = camera.pixel_to_plane(pixel, table_z + config.assumed_height_m)[0]
        detections.append(
            Detection(
                pixel,
                point,
                int(region.sum()),
                rgb[region].mean(axis=0),
                _circular_hue(hue[region]),
            )
        )
    return sorted(detections, key=lambda d: d.pixel[0])


def appearance_cost(a: list[Detection], b: list[Detection]) -> np.ndarray:
    """Distance of mean colours in CIE Lab plus a small relative-area term."""

    def lab(d: Detection) -> np.ndarray:
        return cv2.cvtColor(
            d.colour.reshape(1, 1, 3).astype(np.float32) / 255, cv2.COLOR_RGB2LAB
        ).ravel()

    return np.array(
        [
            [
                np.linalg.norm(lab(x) - lab(y))
                + 10 * abs(x.area_px - y.area_px) / max(x.area_px, y.area_px)
                for y in b
            ]
            for x in a
        ]
    )


def assign_by_appearance(
    reference: list[Detection], observed: list[Detection]
) -> list[int | None]:
    """For each reference object, the observed object that looks most like it (optimal assignment);
    None where fewer objects were observed than referenced.
    """
    if max(len(reference), len(observed)) > 8:
        raise ValueError(
            f"matching supports at most 8 objects, got {len(reference)} and {len(observed)}"
        )
    if not reference or not observed:
        return [None] * len(reference)
    cost = appearance_cost(reference, observed)
    if len(observed) >= len(reference):
        best = min(
            itertools.permutations(range(len(observed)), len(reference)),
            key=lambda p: cost[np.arange(len(reference)), list(p)].sum(),
        )
        return list(best)
    best = min(
        itertools.permutations(range(len(reference)), len(observed)),
        key=lambda p: cost[list(p), np.arange(len(observed))].sum(),
    )
    out: list[int | None] = [None] * len(reference)
    for obs, ref in enumerate(best):
        out[ref] = obs
    return out


class AppearanceRegistry:
    """Stable object ids across frames: the first non-empty detection defines ids 0..N-1 (left to
    right); later detections are put in that order by appearance, None for an object not seen.
    """

    def __init__(self) -> None:
        self.reference: list[Detection] | None = None

    def reset(self) -> None:
        self.reference = None

    def assign(self, detections: list[Detection]) -> list[Detection | None]:
        if self.reference is None:
            if detections:
                self.reference = list(detections)
            return list(detections)
        idx = assign_by_appearance(self.reference, detections)
        return [None if i is None else detections[i] for i in idx]
