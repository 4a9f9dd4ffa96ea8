"""Can a GGUI window open here? Display and Vulkan probing, before any window (or Taichi) work starts.

`check_display` fails fast with one line when there is no desktop session (or the X display does not
open: GLFW would otherwise print its own error and exit the process); `ensure_vulkan_icd` points the
Vulkan loader at lavapipe on a machine without a GPU; `open_window` turns a Vulkan failure into the
one-line `NO_VULKAN` error.
"""
import ctypes
import ctypes.util
import os
from pathlib import Path

from clothlab.app.errors import UserError

NO_DISPLAY = ("no display: clothlab run needs a desktop session (DISPLAY or WAYLAND_DISPLAY); "
              "on a server use `xvfb-run -a clothlab run ...`, or render offscreen with `clothlab render`")
NO_VULKAN = ("no Vulkan: GGUI needs a Vulkan driver (e.g. `apt-get install mesa-vulkan-drivers libvulkan1` "
             "for lavapipe, VK_ICD_FILENAMES=/usr/share/vulkan/icd.d/lvp_icd.x86_64.json), "
             "or render offscreen with `clothlab render`")
LVP_ICD = "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json"


class NoDisplay(UserError):
    """Raised before any window exists; cli prints the one line and exits 2."""


def check_display():
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise NoDisplay(NO_DISPLAY)
    if not os.environ.get("WAYLAND_DISPLAY") and not x_display_opens():
        raise NoDisplay(f"cannot open the X display {os.environ.get('DISPLAY')!r} (is the X server running, "
                        "XAUTHORITY set?); on a server use `xvfb-run -a clothlab run ...`, "
                        "or render offscreen with `clothlab render`")


def x_display_opens():
    """XOpenDisplay through libX11 (what GLFW uses); True if libX11 is not there to ask."""
    name = ctypes.util.find_library("X11") or "libX11.so.6"
    try:
        x11 = ctypes.CDLL(name)
    except OSError:
        return True
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    d = x11.XOpenDisplay(None)
    if not d:
        return False
    x11.XCloseDisplay(d)
    return True


def ensure_vulkan_icd():
    """With no GPU device node and lavapipe installed, point the Vulkan loader at lavapipe.

    The hardware ICDs (intel, radeon) fail without /dev/dri; naming lavapipe avoids a noisy probe.
    """
    if os.environ.get("VK_ICD_FILENAMES") or os.environ.get("VK_DRIVER_FILES"):
        return
    has_gpu_node = Path("/dev/dri").is_dir() or Path("/dev/nvidia0").exists()
    if not has_gpu_node and Path(LVP_ICD).is_file():
        os.environ["VK_ICD_FILENAMES"] = LVP_ICD


def open_window(title, res, fps_limit, show_window=True):
    """ti.ui.Window, turning a Vulkan failure into the one-line NO_VULKAN error."""
    import taichi as ti

    check_display()
    ensure_vulkan_icd()
    # the C++ side prints 'RHI Error ...' itself on failure: keep stderr quiet while we try
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 2)
    try:
        win = ti.ui.Window(title, res, vsync=False, fps_limit=fps_limit, show_window=show_window)
    except Exception:   # RuntimeError("Vulkan must be available for GGUI") or a GLFW failure
        win = None
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    if win is None:
        raise NoDisplay(NO_VULKAN)
    return win
