"""The one atomic-write helper of the app: output places checked up front, files and folders written
whole or not at all, and the temporaries of killed runs swept.

- `check_out_place(path, flag, kind, inputs)`: before any computing, refuse an output place that cannot
  be made: an existing file where a folder is wanted (or the reverse), a file among its ancestors, a
  folder where nothing can be created (`/proc/x`, a read-only mount); a symbolic link; a place that is,
  holds or lies inside one of the command's `inputs`; a folder that the folder rule keeps (it holds
  what clothlab did not write: `app/offscreen/out_rule.py`). The check really creates (and removes) an empty
  probe folder in the nearest existing ancestor, so it holds for root as well.
- `atomic_dir(out)`: `with atomic_dir(out) as d:` write plain files into `d`; on success `d` gets its
  manifest and replaces `out` as a whole (the folder rule is checked again just before), on an error
  or interrupt `d` is removed.
- `atomic_file(path)`: `with atomic_file(path) as tmp:` write `tmp` (same suffix, same folder); on
  success it is renamed onto `path` (and listed in that folder's manifest, where it has one).
- Temporaries are named `.NAME.clothlab-tmp-PID-XXXXXX[.suffix]` beside the target. Every write sweeps
  the target's folder of those whose owning PID is gone (a SIGKILLed run), so none survive a later run.
- Everything is created with the user's umask (plain `mkdir`/`open`): no 0700 folders, no 0600 files.

The libraries (`sim/`, `render/`, `fit/`) write plain files into the places the app hands them.
"""
import contextlib
import ctypes
import errno
import json
import math
import os
import re
import secrets
import shutil
from pathlib import Path

from clothlab.app.errors import UserError
from clothlab.app.offscreen.out_rule import check_apart, check_not_link, check_replaceable, note_file, write_manifest

TAG = "clothlab-tmp"
_TMP_RE = re.compile(r"^\..+\." + TAG + r"-(\d+)-")


def temp_name(target: Path, suffix: str = "") -> Path:
    """A fresh temporary beside `target`, owned by this process."""
    return target.with_name(f".{target.name}.{TAG}-{os.getpid()}-{secrets.token_hex(3)}{suffix}")


def is_temporary(name) -> bool:
    """Whether a file or folder name is one of these temporaries (of any process)."""
    return bool(_TMP_RE.match(os.fsdecode(name)))


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def sweep(folder) -> list:
    """Remove the temporaries in `folder` whose owning process is gone; returns what was removed."""
    folder = Path(folder)
    removed = []
    try:
        names = os.listdir(folder)
    except OSError:
        return removed
    for name in names:
        m = _TMP_RE.match(name)
        if m and not _pid_alive(int(m.group(1))):
            p = folder / name
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    p.unlink()
            removed.append(p)
    return removed


def _nearest_existing(p: Path) -> Path:
    anc = p
    while not os.path.lexists(anc):
        anc = anc.parent
    return anc


def check_out_place(path, flag="--out", kind="dir", inputs=()):
    """Refuse an output place that cannot be written, before any work (one line, `UserError`).
    kind: "dir" (a folder that is created or replaced as a whole: the folder rule), "into" (a folder that
    files are written into, nothing removed) or "file" (a file that is created or replaced).
    inputs: (label, path) pairs of the command's inputs, which the output must be apart from."""
    p = Path(os.path.abspath(os.fspath(path)))
    check_not_link(p, flag, path)
    if kind in ("dir", "into"):
        if p.exists() and not p.is_dir():
            raise UserError(f"{flag} {path}: exists and is not a folder; give a folder path (it is created)")
        if p.is_dir() and kind == "dir":
            _refuse_precious(p, flag, path)
    else:
        if p.is_dir():
            raise UserError(f"{flag} {path}: is a folder; give a file name")
    check_apart(p, inputs, flag, path)
    if kind == "dir" and p.is_dir():
        check_replaceable(p, flag, path)
    anc = _nearest_existing(p.parent)
    if not anc.is_dir():
        raise UserError(f"{flag} {path}: {anc} is a file, so {p.name} cannot be created under it")
    sweep(anc)
    probe = anc / f".{p.name}.{TAG}-{os.getpid()}-probe"
    try:
        os.mkdir(probe)
    except FileExistsError:
        pass
    except OSError as e:
        raise UserError(f"{flag} {path}: cannot create anything in {anc} ({os.strerror(e.errno)})") from None
    with contextlib.suppress(OSError):
        os.rmdir(probe)
    if p.exists() and not os.access(p, os.W_OK):
        raise UserError(f"{flag} {path}: not writable")
    return Path(path)


def _refuse_precious(p: Path, flag, shown):
    """A folder output replaces the folder as a whole: never the root, the home or the working folder
    (or one holding it)."""
    cwd = Path.cwd().resolve()
    r = p.resolve()
    if r == Path(r.anchor) or r == Path.home().resolve() or r == cwd or r in cwd.parents:
        raise UserError(f"{flag} {shown}: the output folder is replaced as a whole; give a new or output folder, "
                        "not the working folder, the home folder, the root or a folder holding them")


# ---------------------------------------------------------------------------------------------- rename

_libc = None


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths (Linux renameat2 RENAME_EXCHANGE); False where unavailable."""
    global _libc
    try:
        if _libc is None:
            _libc = ctypes.CDLL(None, use_errno=True)
        fn = _libc.renameat2
    except (OSError, AttributeError):
        return False
    AT_FDCWD, RENAME_EXCHANGE = -100, 2
    rc = fn(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b), RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _replace_dir(tmp: Path, out: Path):
    if not os.path.lexists(out):
        os.replace(tmp, out)
        return
    if out.is_dir() and not out.is_symlink() and _exchange(tmp, out):
        shutil.rmtree(tmp, ignore_errors=True)     # tmp now holds the old folder
        return
    old = temp_name(out)
    os.replace(out, old)
    os.replace(tmp, out)
    shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def atomic_dir(out, flag="--out", owned=False):
    """`with atomic_dir(out) as d:` write into d; on success d, with its manifest, replaces out as a whole,
    where the folder rule lets it (checked again here: out may have changed while d was written).
    owned: out is a folder of clothlab's own cache, replaced whatever it holds (a damaged entry too)."""
    out = Path(os.path.abspath(os.fspath(out)))
    out.parent.mkdir(parents=True, exist_ok=True)
    sweep(out.parent)
    tmp = temp_name(out)
    os.mkdir(tmp)                                  # umask applies
    try:
        yield tmp
        write_manifest(tmp)
        check_not_link(out, flag)
        if not owned:
            check_replaceable(out, flag)
        _replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


@contextlib.contextmanager
def atomic_file(path):
    """`with atomic_file(path) as tmp:` write the file tmp (same folder, same suffix); renamed onto path."""
    path = Path(os.path.abspath(os.fspath(path)))
    path.parent.mkdir(parents=True, exist_ok=True)
    sweep(path.parent)
    tmp = temp_name(path, path.suffix)
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(f"{tmp} was not written")
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    note_file(path)


# ---------------------------------------------------------------------------------------------- writers

def finite_json(obj):
    """A JSON-safe copy: numpy scalars/arrays to Python, NaN to null, +-inf to "inf"/"-inf" strings."""
    try:
        import numpy as np
    except ImportError:   # pragma: no cover
        np = None
    if isinstance(obj, dict):
        return {str(k): finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_json(v) for v in obj]
    if np is not None:
        if isinstance(obj, np.ndarray):
            return finite_json(obj.tolist())
        if isinstance(obj, np.bool_):
            return bool(obj)
        if isinstance(obj, np.integer):
            return int(obj)
        if isinstance(obj, np.floating):
            obj = float(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, Path):
        return str(obj)
    return obj


def dump_json(obj, fp_or_path, indent=2):
    """Write valid JSON (never a bare NaN/Infinity) to an open file or a plain path."""
    text = json.dumps(finite_json(obj), indent=indent, allow_nan=False) + "\n"
    if hasattr(fp_or_path, "write"):
        fp_or_path.write(text)
    else:
        Path(fp_or_path).write_text(text)


def write_json(path, obj, indent=2):
    """JSON file written atomically (valid JSON: non-finite numbers become null / "inf")."""
    with atomic_file(path) as tmp:
        dump_json(obj, tmp, indent)
    return Path(path)
