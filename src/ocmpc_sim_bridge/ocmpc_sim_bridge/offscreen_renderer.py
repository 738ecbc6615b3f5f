"""Headless RGB-D + segmentation rendering of one MuJoCo camera, fast enough for data collection.

Unlike `mujoco.Renderer`, the EGL context (~30 ms to create) lives as long as this object and
only the per-model MjrContext is rebuilt on `set_model` (a new scene every reset); colour and
depth come from one render pass, and shadows, reflections and skybox are switched off. Set
MUJOCO_GL=egl headless.
"""

from __future__ import annotations

import importlib.util
import sys

import mujoco
import numpy as np


def load_compiler_llvm_first() -> None:
    """Import triton, where installed (CUDA builds of torch bring it), before the first GL
    context. Mesa's EGL loads its own libLLVM; triton's library links another LLVM whose static
    initialisers, run after Mesa's, crash the process (a segfault in `import triton`, e.g. at the
    first `torch.compile` in a process that has rendered). Loaded in this order both work
    (test_fast_rollout). Without triton this is one module look-up."""
    if "triton" not in sys.modules and importlib.util.find_spec("triton") is not None:
        import triton  # noqa: F401


class OffscreenRenderer:
    """Renders the named camera of whatever model was last given to `set_model`."""

    def __init__(self, width: int, height: int) -> None:
        self.width, self.height = int(width), int(height)
        load_compiler_llvm_first()
        self._gl = mujoco.GLContext(self.width, self.height)
        self._gl.make_current()
        self._ctx: mujoco.MjrContext | None = None
        self._model: mujoco.MjModel | None = None
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()

    def set_model(self, model: mujoco.MjModel, camera: str) -> None:
        if model.vis.global_.offwidth < self.width or model.vis.global_.offheight < self.height:
            raise ValueError(
                f"model offscreen buffer {model.vis.global_.offwidth}x"
                f"{model.vis.global_.offheight} is smaller than {self.width}x{self.height}"
            )
        cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam_id < 0:
            raise ValueError(f"model has no camera named '{camera}'")
        self._gl.make_current()
        if self._ctx is not None:
            self._ctx.free()
        self._model = model
        self._scene = mujoco.MjvScene(model, maxgeom=max(100, 4 * model.ngeom))
        for flag in (
            mujoco.mjtRndFlag.mjRND_SHADOW,
            mujoco.mjtRndFlag.mjRND_REFLECTION,
            mujoco.mjtRndFlag.mjRND_SKYBOX,
        ):
            self._scene.flags[flag] = 0
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._ctx)
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = cam_id
        extent = model.stat.extent
        self._near = np.float32(model.vis.map.znear * extent)
        self._far = np.float32(model.vis.map.zfar * extent)

    def render(
        self, data: mujoco.MjData, depth: bool = True, segmentation: bool = False
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Return (rgb uint8 HxWx3, depth float32 HxW metres or None, geom-id int32 HxW or None).

        Depth is REP 118 (along the optical axis); segmentation is the geom id per pixel, -1 for
        none.
        """
        if self._ctx is None:
            raise RuntimeError("OffscreenRenderer.render called before set_model")
        self._gl.make_current()
        mujoco.mjv_updateScene(
            self._model,
            data,
            self._option,
            None,
            self._camera,
            mujoco.mjtCatBit.mjCAT_ALL.value,
            self._scene,
        )
        mujoco.mjr_render(self._rect, self._scene, self._ctx)
        rgb = np.empty((self.height, self.width, 3), np.uint8)
        zbuf = np.empty((self.height, self.width), np.float32) if depth else None
        mujoco.mjr_readPixels(rgb, zbuf, self._rect, self._ctx)
        rgb = np.flipud(rgb)
        depth_m = np.flipud(self._linearise(zbuf)) if depth else None
        seg = np.flipud(self._segmentation()) if segmentation else None
        return np.ascontiguousarray(rgb), depth_m, seg

    def _linearise(self, zbuf: np.ndarray) -> np.ndarray:
        """Reverse-Z window depth -> metric depth (the inverse of MuJoCo's perspective
        projection).
        """
        far, near = self._far, self._near
        c = np.float32(-0.5) * (-(far + near) / (far - near)) - np.float32(0.5)
        d = np.float32(-0.5) * (-(np.float32(2) * far * near) / (far - near))
        return (d / (zbuf.astype(np.float64) + c)).astype(np.float32)

    def _segmentation(self) -> np.ndarray:
        flags = self._scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 1
        flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 1
        try:
            mujoco.mjr_render(self._rect, self._scene, self._ctx)
            ids = np.empty((self.height, self.width, 3), np.uint8)
            mujoco.mjr_readPixels(ids, None, self._rect, self._ctx)
        finally:
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 0
            flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 0
        segid = (
            ids[..., 0].astype(np.int32)
            + (ids[..., 1].astype(np.int32) << 8)
            + (ids[..., 2].astype(np.int32) << 16)
        )
        lookup = np.full(self._scene.ngeom + 1, -1, np.int32)
        for g in self._scene.geoms[: self._scene.ngeom]:
            if g.segid != -1 and g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                lookup[g.segid + 1] = g.objid
        return lookup[np.clip(segid, 0, len(lookup) - 1)]

    def close(self) -> None:
        if self._gl is not None:
            self._gl.make_current()
            if self._ctx is not None:
                self._ctx.free()
                self._ctx = None
            self._gl.free()
            self._gl = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: GL may already be gone
            pass
