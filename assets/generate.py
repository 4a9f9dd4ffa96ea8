"""Regenerates the small committed assets of the simulator (deterministic):
assets/heightmaps/hills.png (256x256, 16-bit grey: smooth hills, 0..1 -> 0..65535) and
assets/masks/holes.png (256x256, 8-bit: white = cloth, black = three round holes and a slit).
Run: .venv/bin/python assets/generate.py"""
from pathlib import Path

import numpy as np
from PIL import Image

HERE = Path(__file__).resolve().parent


def hills(n=256):
    u, v = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))   # u: columns (local x), v: rows (local z)
    h = (0.35 * np.sin(2 * np.pi * (1.3 * u + 0.2)) * np.sin(2 * np.pi * (1.1 * v + 0.1))
         + 0.25 * np.exp(-((u - 0.7) ** 2 + (v - 0.3) ** 2) / 0.02)
         + 0.15 * np.cos(2 * np.pi * (2.7 * u - 1.9 * v)))
    h = (h - h.min()) / (h.max() - h.min())
    return (h * 65535).round().astype(np.uint16)


def holes(n=256):
    yy, xx = np.mgrid[0:n, 0:n] / (n - 1)      # rows down, columns right
    m = np.ones((n, n), np.uint8) * 255
    for cx, cy, r in ((0.30, 0.35, 0.09), (0.68, 0.45, 0.07), (0.45, 0.72, 0.06)):
        m[(xx - cx) ** 2 + (yy - cy) ** 2 < r * r] = 0
    m[(np.abs(xx - 0.5) < 0.015) & (yy > 0.82) & (yy < 0.97)] = 0    # a slit near the bottom edge
    return m


if __name__ == "__main__":
    Image.fromarray(hills()).save(HERE / "heightmaps" / "hills.png")
    Image.fromarray(holes()).save(HERE / "masks" / "holes.png")
    print("wrote", HERE / "heightmaps" / "hills.png", HERE / "masks" / "holes.png")
