"""The one place that turns TOML / CLI values into parameter dataclasses and validates them.

Helpers here raise `UserError` naming the file and the field, e.g.
"scene drape.toml: [sphere] radius must be a positive number, got -1".
"""
import dataclasses
import math
import tomllib
from pathlib import Path

from clothlab.app.errors import UserError

from clothlab.app.scene.assets import ASSETS, SCENES_DIR  # noqa: F401  (re-exported for the scene readers)


MAX_TEXT_BYTES = 16 << 20
"""Largest scene file or input script read (16 MiB): every real one is a few kB."""

MAX_NESTING = 32
"""Deepest nesting of arrays and tables (objects) in a scene file or input script: real ones nest 4 deep;
the parsers recurse per level, so this bound comes before them."""


def read_text(path, what) -> str:
    """A text input file as str: UTF-8, at most MAX_TEXT_BYTES, nested at most MAX_NESTING deep.
    Errors name the file (`what` is e.g. "scene" or "script")."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{what} {path}: no such file")
    try:
        size = path.stat().st_size
        if size > MAX_TEXT_BYTES:
            raise UserError(f"{what} {path}: {size} bytes, more than a {what} file may hold ({MAX_TEXT_BYTES} bytes)")
        data = path.read_bytes()
    except OSError as e:
        raise UserError(f"{what} {path}: cannot read ({e.strerror or e})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise UserError(f"{what} {path}: not a UTF-8 text file (byte 0x{data[e.start]:02x} at offset {e.start})") from None
    depth = nesting_depth(text)
    if depth > MAX_NESTING:
        raise UserError(f"{what} {path}: nested {depth} deep, more than the {MAX_NESTING} levels a {what} file may have")
    return text


def nesting_depth(text: str) -> int:
    """Deepest nesting of [ ] and { } outside quoted strings (an upper bound on what a TOML or JSON parser
    recurses through; comments are counted too, which can only over-count)."""
    import re

    import numpy as np

    bare = re.sub(r'"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'', "", text)
    b = np.frombuffer(bare.encode("utf-8"), np.uint8)
    step = (b == ord("[")).astype(np.int64) + (b == ord("{")) - (b == ord("]")) - (b == ord("}"))
    return int(np.cumsum(step).max(initial=0))


def read_toml(path) -> dict:
    path = Path(path)
    text = read_text(path, "scene")
    try:
        return tomllib.loads(text)
    except ValueError as e:            # TOMLDecodeError, or an integer of over 4300 digits
        raise UserError(f"{path}: not valid TOML ({e})") from None
    except UnicodeDecodeError as e:
        raise UserError(f"{path}: not valid TOML (not UTF-8 text: byte {e.start})") from None
    except RecursionError:
        raise UserError(f"{path}: not valid TOML (nested too deeply)") from None


def check_keys(table: dict, allowed, where: str):
    """Reject unknown keys so typos in configs are caught, naming the field."""
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise UserError(f"{where}: unknown field {unknown[0]!r} (allowed: {', '.join(sorted(allowed))})")


def get_number(table, key, where, default=None, lo=None, hi=None, integer=False, lo_open=False):
    v = table.get(key, default)
    if v is None:
        raise UserError(f"{where}: field {key!r} is required")
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
        kind = "an integer" if integer else "a number"
        raise UserError(f"{where}: field {key!r} must be {kind}, got {v!r}")
    if v != v or v in (float("inf"), float("-inf")):
        raise UserError(f"{where}: field {key!r} must be finite, got {v!r}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise UserError(f"{where}: field {key!r} must be {'>' if lo_open else '>='} {lo}, got {v!r}")
    if hi is not None and v > hi:
        raise UserError(f"{where}: field {key!r} must be <= {hi}, got {v!r}")
    return int(v) if integer else float(v)


VEC_LIMIT = 1e4
"""Largest magnitude of any vector component in a scene file (positions in m, directions, colours):
a scene is metres across, so anything beyond this is a typo, and it keeps float32 arithmetic finite."""

RATES = (60.0, 100.0)
"""The fixed step rates (steps per simulated second) the app runs: `--rate` and `[sim] rate` alike."""


def check_vec(v, where, n=3, limit=VEC_LIMIT, nonzero=False):
    """The one rule for a vector given anywhere (scene TOML, input scripts, the panel): a list of n
    finite numbers, each of magnitude <= limit, and not the zero vector where a direction is meant.
    `where` names the field; returns a tuple of floats."""
    if (not isinstance(v, (list, tuple)) or len(v) != n
            or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v)):
        raise UserError(f"{where} must be a list of {n} numbers, got {v!r}")
    if not all(math.isfinite(c) for c in v):
        raise UserError(f"{where} must be {n} finite numbers, got {list(v)!r}")
    if any(abs(c) > limit for c in v):
        raise UserError(f"{where} must have components in -{limit:g}..{limit:g}, got {list(v)!r}")
    if nonzero and sum(float(c) * float(c) for c in v) < 1e-12:
        raise UserError(f"{where} must not be the zero vector, got {list(v)!r}")
    return tuple(float(c) for c in v)


def get_vec(table, key, where, n=3, default=None, limit=VEC_LIMIT, nonzero=False):
    v = table.get(key, default)
    if v is None:
        raise UserError(f"{where}: field {key!r} is required")
    return check_vec(v, f"{where}: field {key!r}", n, limit, nonzero)


def check_rate(v, where):
    """The one rule for the fixed step rate: one of RATES (the CLI's --rate choices)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or float(v) not in RATES:
        raise UserError(f"{where} must be one of {', '.join(f'{r:g}' for r in RATES)} steps per second, got {v!r}")
    return float(v)


def get_rate(table, key, where):
    return check_rate(table.get(key), f"{where}: field {key!r}")


def get_bool(table, key, where, default=None):
    v = table.get(key, default)
    if not isinstance(v, bool):
        raise UserError(f"{where}: field {key!r} must be true or false, got {v!r}")
    return v


def get_choice(table, key, where, choices, default=None):
    v = table.get(key, default)
    if v not in choices:
        raise UserError(f"{where}: field {key!r} must be one of {', '.join(map(str, choices))}, got {v!r}")
    return v


SEED_MAX = 2 ** 32 - 1
"""Seeds are integers 0..SEED_MAX (the jitter of a scene, synthetic materials): one rule on every command."""


def check_seed(v, where):
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= SEED_MAX:
        raise UserError(f"{where} must be an integer in 0..{SEED_MAX}, got {v!r}")
    return v


def seed_arg(text):
    """argparse type of every --seed: an integer in 0..SEED_MAX (argparse prints the one line)."""
    import argparse

    try:
        v = int(text)
    except ValueError:
        v = None
    if v is None or not 0 <= v <= SEED_MAX:
        raise argparse.ArgumentTypeError(f"must be an integer in 0..{SEED_MAX}, got {text!r}")
    return v


def scene_path(name_or_path) -> Path:
    """A scene is a name of assets/scenes/NAME.toml or a path to a TOML file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise UserError(f"scene file {p} does not exist")
        return p
    cand = SCENES_DIR / f"{name_or_path}.toml"
    if not cand.is_file():
        names = sorted(q.stem for q in SCENES_DIR.glob("*.toml"))
        raise UserError(f"unknown scene {name_or_path!r} (known: {', '.join(names) or 'none'}; or give a path to a .toml)")
    return cand


def list_scenes():
    return sorted(q.stem for q in SCENES_DIR.glob("*.toml"))


def replace_checked(obj, where, **changes):
    """dataclasses.replace that names the field on a bad override."""
    names = {f.name for f in dataclasses.fields(obj)}
    for k in changes:
        if k not in names:
            raise UserError(f"{where}: unknown field {k!r}")
    return dataclasses.replace(obj, **changes)


MAX_IMAGE_PIXELS = 8192 * 8192
"""Pixels an image a scene names (a hole mask, a height map, a gobo) may declare: checked before decoding."""


def open_image(path, where):
    """An image a scene names, decoded with its declared size checked first (PIL reads the header lazily);
    -> a loaded PIL image. UserError naming the file when it is not an image, is cut or declares too many pixels."""
    import warnings

    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")          # PIL's DecompressionBombWarning, EXIF warnings
            im = Image.open(path)
            w, h = im.size
            if w * h > MAX_IMAGE_PIXELS:
                im.close()
                raise UserError(f"{where}: {path} declares {w} x {h} pixels, more than the {MAX_IMAGE_PIXELS} "
                                "(8192 x 8192) an image may have")
            im.load()
            return im
    except UserError:
        raise
    except Image.DecompressionBombError:     # (PIL refuses far larger ones before it tells the size)
        raise UserError(f"{where}: {path} declares more than the {MAX_IMAGE_PIXELS} (8192 x 8192) pixels an image "
                        "may have") from None
    except (OSError, ValueError, SyntaxError) as e:
        raise UserError(f"{where}: {path} is not a readable image ({' '.join(str(e).split())})") from None
