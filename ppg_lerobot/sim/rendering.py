"""A MuJoCo renderer on a machine without a display, set up when the simulator makes it (never on import), and
leaving MuJoCo's own GL backend to every other renderer in the process."""

from __future__ import annotations

import contextlib
import os

import mujoco
import numpy as np


@contextlib.contextmanager
def _headless_gl_backend():
    """EGL for the renderers made inside this block, where MuJoCo's own choice cannot work: no display and
    GLFW (MuJoCo's default when MUJOCO_GL is unset) or no backend at all. MuJoCo's choice is restored
    afterwards, so that other renderers in the process keep it."""
    from mujoco.rendering.classic import gl_context

    chosen = getattr(gl_context, "GLContext", None)
    module, name = getattr(chosen, "__module__", ""), getattr(chosen, "__name__", "")
    needs_egl = module.startswith("mujoco.glfw") or name == "_MissingGLContext" or chosen is None
    if os.environ.get("DISPLAY") or not needs_egl:
        yield
        return
    from mujoco.egl import GLContext as EGLContext

    gl_context.GLContext = EGLContext
    try:
        yield
    finally:
        gl_context.GLContext = chosen


def _load_other_llvms_first() -> None:
    """Mesa's software renderer (llvmpipe, behind EGL without a GPU) loads its LLVM with the first GL
    context; a library with another LLVM built in that is loaded after it segfaults the process. Triton
    is one (CUDA builds of torch ship it, and torch.compile and torchvision.ops load it): load it first."""
    with contextlib.suppress(ImportError):
        import triton._C.libtriton  # noqa: F401


def headless_renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    """A renderer that works without a display, whatever MUJOCO_GL said when mujoco was imported."""
    _load_other_llvms_first()
    try:
        with _headless_gl_backend():
            return mujoco.Renderer(model, height, width)
    except (mujoco.FatalError, ImportError) as err:
        raise RuntimeError(
            "MuJoCo could not create an OpenGL context for rendering. Headless machines need EGL "
            "(Debian: libegl1 libegl-mesa0 libgl1-mesa-dri), or set MUJOCO_GL to a backend that works here."
        ) from err


def render_rgbd(renderer: mujoco.Renderer, data: mujoco.MjData, camera: int) -> tuple[np.ndarray, np.ndarray]:
    """Colour and depth (metres along the optical axis) from one render pass.

    ``mujoco.Renderer`` renders the scene once for colour and again for depth; both buffers of one pass
    hold the same pixels (a test compares them with the Renderer's), for half the rendering time. The
    depth conversion is the Renderer's own (MuJoCo 4.0.1's reversed-Z mapping, in float64 then float32).
    """
    renderer.update_scene(data, camera=camera)
    context = renderer._gl_context
    if context:
        context.make_current()
    rgb = np.empty((renderer.height, renderer.width, 3), dtype=np.uint8)
    buffer = np.empty((renderer.height, renderer.width), dtype=np.float32)
    mujoco.mjr_render(renderer._rect, renderer.scene, renderer._mjr_context)
    mujoco.mjr_readPixels(rgb, buffer, renderer._rect, renderer._mjr_context)
    model = renderer.model
    znear = np.float32(model.vis.map.znear * model.stat.extent)
    zfar = np.float32(model.vis.map.zfar * model.stat.extent)
    ndc = buffer.astype(np.float64)
    if renderer.scene.camera[0].orthographic:
        metric = zfar - ndc * (zfar - znear)
    else:
        c_coef = np.float32(-0.5) * (-(zfar + znear) / (zfar - znear)) - np.float32(0.5)
        d_coef = np.float32(-0.5) * (-(np.float32(2) * zfar * znear) / (zfar - znear))
        metric = d_coef / (ndc + c_coef)
    depth = metric.astype(np.float32)
    if context:  # offscreen buffers come bottom row first
        rgb, depth = np.flipud(rgb), np.flipud(depth)
    return np.ascontiguousarray(rgb), np.ascontiguousarray(depth)
