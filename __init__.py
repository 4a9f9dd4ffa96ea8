"""clothlab: an interactive cloth sandbox on Taichi.

The installed package is `clothlab`; its parts are `clothlab.sim` (the cloth), `clothlab.render` (the per-pixel
renderer), `clothlab.fit` (the BTF fit) and `clothlab.app` (the command line, the window, the lesson and the
benchmarks, which join them). Importing any of them leaves Taichi as it is: only the `clothlab` command tunes it.
"""
from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("clothlab")
except _metadata.PackageNotFoundError:       # a checkout that was never installed
    __version__ = "0+unknown"
