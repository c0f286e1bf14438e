"""A MuJoCo renderer on a machine without a display, set up when the simulator makes it (never on import), and
leaving MuJoCo's own GL backend to every other renderer in the process."""

from __future__ import annotations

import contextlib
import os

import mujoco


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
