"""Cloth materials: the fitted maps of a `clothlab fit` output folder, or plain texture mapping.

Shading (eq. 2.10, generalised to per-texel maps):
    P = I_A ⊗ K_A·T_amb + Σ I_D,k a_k ⊗ K_D·T_alb + Σ I_S,k a_k ⊗ K_S·T_spec
- fitted material: T_amb = ambient.png, T_alb = albedo.png (|n|·T, what the fit says the renderer
  multiplies), T_spec = specular.png, K_* = 1, exponent = report.json `exponent.improved`;
- plain material (fig. 2.9 "texture mapping only"): T_amb = T_alb = the cloth texture T, T_spec = 1,
  scalar K_A, K_D, K_S.
Maps are kept as numpy arrays (H, W, 3) in image order (row 0 = top); the renderer uploads them to
fields indexed [col, row-from-bottom] (OpenGL uv, docs/ARCHITECTURE.md).
"""
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import RenderError


@dataclass
class Material:
    """The cloth's maps (eq. 2.10): albedo T_alb, ambient T_amb and specular T_spec, (H, W, 3) float32 in [0, 1],
    image rows top down; normal: decoded tangent-space normals (H, W, 3), OpenGL green, or None; exponent: the
    Blinn-Phong exponent (eq. 2.8); k_ambient, k_diffuse, k_specular: K_A, K_D, K_S; normal_convention: how the
    file stored green ("opengl" or "directx"); name; source: the folder it was read from (None: built in code);
    extra: what else the reader found (the maps' size). `load_material` builds one from a folder."""
    albedo: np.ndarray                      # T_alb (H, W, 3) in [0, 1]
    ambient: np.ndarray                     # T_amb
    specular: np.ndarray                    # T_spec
    normal: np.ndarray | None = None        # decoded tangent-space normals (H, W, 3), OpenGL green; None = no map
    exponent: float = 32.0                  # Blinn-Phong exponent (eq. 2.8)
    k_ambient: float = 1.0
    k_diffuse: float = 1.0
    k_specular: float = 1.0
    normal_convention: str = "opengl"
    name: str = "plain"
    source: str | None = None
    extra: dict = field(default_factory=dict)


def decode_normal_map(rgb8, convention="opengl"):
    """8-bit RGB → tangent-space normals, eq. 2.11 n = 2·T/255 − 1 with the midpoint snapped so that
    T = 128 decodes to exactly 0 ((128, 128, 255) = (0, 0, 1), the flat map): n = (T−128)/127 above,
    (T−128)/128 below. DirectX maps store −y in green; they are turned into the OpenGL frame here."""
    t = np.asarray(rgb8, dtype=np.float32)
    n = np.where(t >= 128, (t - 128.0) / 127.0, (t - 128.0) / 128.0).astype(np.float32)
    if convention == "directx":
        n[..., 1] = -n[..., 1]
    elif convention != "opengl":
        raise ValueError(f"normal convention must be opengl or directx, got {convention!r}")
    return n


MAX_MAP_PIXELS = 8192 * 8192     # a map's size, read from its header before its pixels are decoded


def _read_rgb(path: Path, what: str):
    import struct
    import warnings

    from PIL import Image, UnidentifiedImageError

    again = "re-run `clothlab fit` or replace the file"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")              # PIL's DecompressionBombWarning, EXIF warnings
            with Image.open(path) as im:                 # (lazy: the header only)
                w, h = im.size
                if w * h > MAX_MAP_PIXELS:
                    raise RenderError(f"{path}: the {what} image declares {w} x {h} pixels, more than the "
                                      f"{MAX_MAP_PIXELS} (8192 x 8192) a map may have; {again}")
                im.load()
                if im.mode in ("I;16", "I;16B", "I"):
                    a = np.asarray(im, dtype=np.float32) / 65535.0
                    return np.repeat(a[..., None], 3, axis=2), 16
                return np.asarray(im.convert("RGB")), 8
    except RenderError:
        raise
    except Image.DecompressionBombError:
        raise RenderError(f"{path}: the {what} image declares more than {MAX_MAP_PIXELS} (8192 x 8192) pixels; "
                          f"{again}") from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError, EOFError, IndexError, KeyError, TypeError,
            struct.error) as e:
        msg = " ".join(str(e).split())
        raise RenderError(f"{path}: cannot read the {what} image ({msg}); {again}") from None


def _unit(img8):
    img, bits = img8
    return (img.astype(np.float32) / 255.0) if bits == 8 else img.astype(np.float32)


def load_material(directory) -> Material:
    """Read a `clothlab fit` output folder (normal.png, albedo.png, ambient.png, specular.png, report.json)."""
    d = Path(directory)
    if not d.is_dir():
        raise RenderError(f"material folder {d} does not exist (give the --out folder of `clothlab fit`)")
    report = {}
    rp = d / "report.json"
    if rp.is_file():
        try:
            report = json.loads(rp.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as e:
            raise RenderError(f"{rp}: not valid JSON ({e})") from None
        except OSError as e:
            raise RenderError(f"{rp}: cannot be read ({e.strerror})") from None
        if not isinstance(report, dict):
            raise RenderError(f"{rp}: expected a JSON object")
    conv = report.get("normal_convention", "opengl")
    if conv not in ("opengl", "directx"):
        raise RenderError(f"{rp}: normal_convention must be 'opengl' or 'directx', got {conv!r}")
    exponent = 32.0
    ex = report.get("exponent")
    if isinstance(ex, dict) and "improved" in ex:
        exponent = ex["improved"]
    elif isinstance(ex, (int, float)):
        exponent = ex
    if isinstance(exponent, bool) or not isinstance(exponent, (int, float)) or not 0 < exponent <= 10000:
        raise RenderError(f"{rp}: exponent.improved must be a positive number, got {exponent!r}")

    np_path = d / "normal.png"
    if not np_path.is_file():
        raise RenderError(f"material folder {d}: normal.png is missing (is this a `clothlab fit` output folder?)")
    img, bits = _read_rgb(np_path, "normal map")
    if bits == 16:
        img = np.round(img * 255).astype(np.uint8)
    normal = decode_normal_map(img, conv)
    h, w = normal.shape[:2]

    def optional(name, default):
        p = d / name
        if not p.is_file():
            return default
        a = _unit(_read_rgb(p, name[:-4]))
        return a

    albedo = optional("albedo.png", None)
    if albedo is None:
        albedo = optional("diffuse.png", None)
    if albedo is None:
        raise RenderError(f"material folder {d}: albedo.png (or diffuse.png) is missing")
    ambient = optional("ambient.png", np.zeros((1, 1, 3), np.float32))
    specular = optional("specular.png", np.zeros((1, 1, 3), np.float32))
    return Material(albedo=albedo, ambient=ambient, specular=specular, normal=normal,
                    exponent=float(exponent), normal_convention=conv, name=d.name, source=str(d),
                    extra={"size": [h, w]})


def plain_material(color=(0.75, 0.22, 0.18), texture=None, ka=0.35, kd=1.0, ks=0.25, exponent=32.0,
                   normal=None) -> Material:
    """Plain texture mapping (fig. 2.9 left): T = texture (H, W, 3 in [0, 1]) or a constant colour."""
    t = np.asarray(texture, np.float32) if texture is not None else np.asarray(color, np.float32).reshape(1, 1, 3)
    return Material(albedo=t, ambient=t, specular=np.ones((1, 1, 3), np.float32), normal=normal,
                    exponent=float(exponent), k_ambient=ka, k_diffuse=kd, k_specular=ks, name="plain")


def flat_normal_map(size=4):
    """The neutral map (128, 128, 255) decoded: all (0, 0, 1)."""
    return decode_normal_map(np.tile(np.array([128, 128, 255], np.uint8), (size, size, 1)))
