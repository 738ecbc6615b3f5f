"""The models' view of any camera: the table's region of interest, cropped and resized to the
models' square input size, with the pinhole camera model of the result.

The models are trained on small square top-down images (128 px). A real Kinect V2 sends 1920x1080
or 960x540 frames; the sim's `model` camera sends 128x128. A `ModelView` maps any of them to the
same kind of input: the ROI (a square on the table, metres in `base`) is projected into the image,
the smallest square crop holding it is cut out (aspect kept) and resized to `size` px. A crop and a
resize of a pinhole image is again a pinhole image, so the view has its own exact `CameraModel`,
and everything downstream (segmentation, tracking, planning) works in view pixels. When the camera
image already is the view (the sim's `model` camera), the crop is the whole image and nothing is
resampled. Nothing else in the project resizes camera images.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .camera_model import CameraModel

MODEL_SIZE = 128  # the shipped models' input size
# The table square the models were trained on: the sim's training camera (0.6 m above the table,
# 53.8 deg vertical field of view) sees 2 * 0.6 * tan(26.9 deg) = 0.609 m of it around (0.65, 0).
ROI_CENTRE_XY = (0.65, 0.0)
ROI_SIDE_M = 0.609


class ModelViewError(ValueError):
    """The ROI does not fit in the camera image, or an image does not match the camera."""


@dataclass(frozen=True)
class ModelView:
    camera: CameraModel  # the full camera image's model
    x0: int  # crop: top-left pixel and side, in full-image pixels
    y0: int
    side: int
    size: int  # the view's side (the models' input size)
    view_camera: CameraModel = field(repr=False)

    @classmethod
    def for_camera(
        cls,
        camera: CameraModel,
        size: int = MODEL_SIZE,
        centre_xy: tuple[float, float] = ROI_CENTRE_XY,
        side_m: float = ROI_SIDE_M,
        table_z: float = 0.0,
    ) -> "ModelView":
        """The view of the ROI square (centre, side, on the plane z = table_z) in `camera`'s
        image."""
        cx, cy = centre_xy
        h = side_m / 2
        corners = np.array([[cx + dx, cy + dy, table_z] for dx in (-h, h) for dy in (-h, h)])
        px = camera.project(corners)
        if not np.isfinite(px).all():
            raise ModelViewError("the table ROI is not in front of the camera")
        lo, hi = px.min(0), px.max(0)  # continuous coordinates (pixel centres are integers)
        side = int(round(max(hi - lo)))
        mid = (lo + hi) / 2
        x0, y0 = (int(round(m + 0.5 - side / 2)) for m in mid)
        if (
            camera.width == camera.height
            and abs(side - camera.width) <= 2
            and abs(x0) <= 1
            and abs(y0) <= 1
        ):
            x0, y0, side = 0, 0, camera.width  # the image already is the view
        if x0 < 0 or y0 < 0 or x0 + side > camera.width or y0 + side > camera.height:
            raise ModelViewError(
                f"the table ROI ({side_m:.3f} m square around ({cx:.3f}, {cy:.3f})) needs pixels "
                f"[{x0}, {x0 + side}) x [{y0}, {y0 + side}) but the image is "
                f"{camera.width}x{camera.height}: move the camera up or shrink the ROI"
            )
        scale = size / side
        K = camera.K.copy()
        K[0, 0] *= scale
        K[1, 1] *= scale
        K[0, 2] = (K[0, 2] + 0.5 - x0) * scale - 0.5
        K[1, 2] = (K[1, 2] + 0.5 - y0) * scale - 0.5
        view = CameraModel(K, size, size, camera.T_base_camera)
        return cls(camera, x0, y0, side, size, view)

    @classmethod
    def for_image(
        cls, camera: CameraModel, width: int, height: int, size: int = MODEL_SIZE
    ) -> "ModelView":
        """The view of an image of `width` x `height` taken by `camera` at another resolution (a
        goal photo, say): the camera is scaled to that size first; the aspect ratio must agree."""
        if (width, height) != (camera.width, camera.height):
            aspect = camera.width / camera.height
            if abs(width / height - aspect) > 0.01 * aspect:
                raise ModelViewError(
                    f"image {width}x{height} has another aspect ratio than the camera's "
                    f"{camera.width}x{camera.height}"
                )
            camera = camera.resized(width, height)
        return cls.for_camera(camera, size)

    @property
    def identity(self) -> bool:
        return self.side == self.size and self.x0 == 0 and self.y0 == 0

    def _check(self, image: np.ndarray, what: str) -> None:
        if image.shape[:2] != (self.camera.height, self.camera.width):
            raise ModelViewError(
                f"{what} is {image.shape[1]}x{image.shape[0]} but the camera is "
                f"{self.camera.width}x{self.camera.height}"
            )

    def image(self, rgb: np.ndarray) -> np.ndarray:
        """(H, W, 3) camera colour image -> (size, size, 3) view (area-averaged)."""
        self._check(rgb, "colour image")
        crop = rgb[self.y0 : self.y0 + self.side, self.x0 : self.x0 + self.side]
        if self.identity:
            return np.ascontiguousarray(crop)
        return cv2.resize(crop, (self.size, self.size), interpolation=cv2.INTER_AREA)

    def depth(self, depth: np.ndarray) -> np.ndarray:
        """(H, W) depth image -> (size, size) view; nearest sample, so invalid pixels stay invalid
        instead of being averaged with valid ones."""
        self._check(depth, "depth image")
        crop = depth[self.y0 : self.y0 + self.side, self.x0 : self.x0 + self.side]
        if self.identity:
            return np.ascontiguousarray(crop)
        # the source pixel under each view pixel's centre (cv2 INTER_NEAREST is not centred)
        idx = np.floor((np.arange(self.size) + 0.5) * (self.side / self.size)).astype(int)
        return crop[np.ix_(idx, idx)]

    def to_view_px(self, pixels: np.ndarray) -> np.ndarray:
        """Full-image pixels -> view pixels."""
        p = np.asarray(pixels, dtype=np.float64)
        return (p + 0.5 - np.array([self.x0, self.y0])) * (self.size / self.side) - 0.5

    def to_camera_px(self, view_pixels: np.ndarray) -> np.ndarray:
        """View pixels -> full-image pixels."""
        p = np.asarray(view_pixels, dtype=np.float64)
        return (p + 0.5) * (self.side / self.size) - 0.5 + np.array([self.x0, self.y0])


def to_view(
    camera: CameraModel, rgb: np.ndarray, size: int = MODEL_SIZE
) -> tuple[ModelView, np.ndarray]:
    """The view of a colour image taken by `camera` (at any resolution of its aspect) and the view
    image itself."""
    view = ModelView.for_image(camera, rgb.shape[1], rgb.shape[0], size)
    return view, view.image(rgb)


def require_view_camera(camera: CameraModel, size: int) -> None:
    """Controllers work in the model view; a full camera image given to them is a caller's bug."""
    if (camera.width, camera.height) != (size, size):
        raise ModelViewError(
            f"camera is {camera.width}x{camera.height} but the model works on {size}x{size} "
            "views: pass ModelView.for_camera(camera).view_camera and view images"
        )
