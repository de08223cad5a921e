"""The scene's offscreen renderer: colour and depth from one render pass (stateful, GL).

Creating a renderer is slow: make one per process (after any fork) and reuse it for every
frame. MUJOCO_GL must be set before mujoco is imported: the sim_worker package sets it to egl
(headless on the CPU) unless the environment says otherwise.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

from sim_worker.errors import SceneError


class RgbdRenderer(mujoco.Renderer):
    """mujoco.Renderer that reads colour and depth from one render pass.

    The stock renderer renders the scene twice for RGB then depth (once per mode); the depth
    buffer of the colour pass holds the same geometry, so one mjr_render and one mjr_readPixels
    give both, at about half the cost. Uses the stock renderer's GL state (private attributes,
    checked against mujoco 4.0.1 by tests/sim_worker/test_scene.py, which compares with the
    stock depth mode).
    """

    def render_rgbd(self) -> tuple[np.ndarray, np.ndarray]:
        """rgb (H, W, 3) uint8 and z-depth (H, W) float32 metres of the current scene."""
        if self._mjr_context is None:
            raise SceneError("render_rgbd called after close()")
        if self._gl_context:
            self._gl_context.make_current()
        rgb = np.empty((self._height, self._width, 3), np.uint8)
        raw = np.empty((self._height, self._width), np.float32)
        mujoco.mjr_render(self._rect, self._scene, self._mjr_context)
        mujoco.mjr_readPixels(rgb, raw, self._rect, self._mjr_context)
        # Reversed-Z (mjDEPTH_ZEROFAR) buffer -> metric z-depth, as mujoco.Renderer does it.
        extent = self._model.stat.extent
        znear = np.float32(self._model.vis.map.znear * extent)
        zfar = np.float32(self._model.vis.map.zfar * extent)
        c_coef = -(zfar + znear) / (zfar - znear)
        d_coef = -(np.float32(2) * zfar * znear) / (zfar - znear)
        c_coef = np.float32(-0.5) * c_coef - np.float32(0.5)
        d_coef = np.float32(-0.5) * d_coef
        depth = (d_coef / (raw.astype(np.float64) + c_coef)).astype(np.float32)
        return np.flipud(rgb).copy(), np.flipud(depth).copy()


def make_renderer(model: mujoco.MjModel, width_px: int, height_px: int) -> RgbdRenderer:
    """An RgbdRenderer of width_px x height_px, or SceneError saying why there is none."""
    try:
        return RgbdRenderer(model, height_px, width_px)
    except Exception as exc:  # mujoco raises plain Exceptions when no GL context exists
        raise SceneError(
            f"cannot create a {width_px}x{height_px} renderer "
            f"(MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}; use egl): {exc}"
        ) from exc
