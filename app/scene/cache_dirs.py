"""Cache folders that are usable or replaced: clothlab's material cache and Taichi's kernel cache.

A cache is only ever a speed-up, so a cache place that cannot be written (`CLOTHLAB_CACHE` under a file, a
read-only home, a full disk) never stops a command: `usable(path, what)` probes it and, when it cannot be
written, says so in one line (a `CacheNote`) and returns a private temporary folder for this run instead
(`$TMPDIR/clothlab-<what>-<uid>`, created 0700 and used only when it is a real folder owned by this user;
otherwise a fresh `mkdtemp`). The same place gives one answer (and one line) per process.

A `CacheNote` is a Python warning: `clothlab` (app/commands/cli.py) shows it as one line `clothlab: ...` when the command
ends and drops it when the command refuses its input, whose one line is then all that stderr holds.
"""
import os
import tempfile
import warnings
from pathlib import Path

_chosen = {}


class CacheNote(UserWarning):
    """A cache moved to a temporary place or an entry rebuilt: one line for the user, never an error."""


def note(text: str):
    warnings.warn(text, CacheNote, stacklevel=2)


def cannot_write(path: Path):
    """None if `path` is (or can be made) a folder this process can create files in, else the reason."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".clothlab-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        return e.strerror or type(e).__name__
    return None


def _private_temp(tag: str) -> Path:
    p = Path(tempfile.gettempdir()) / f"clothlab-{tag}-{os.getuid()}"
    try:
        p.mkdir(mode=0o700, exist_ok=True)
        st = os.lstat(p)
        import stat

        if stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid() and cannot_write(p) is None:
            return p
    except OSError:
        pass
    return Path(tempfile.mkdtemp(prefix=f"clothlab-{tag}-"))


def usable(path, what: str, tag: str) -> Path:
    """`path` if it can be written, else a temporary folder (reported once in one line naming `what`)."""
    path = Path(path)
    key = (str(path), tag)
    if key not in _chosen:
        why = cannot_write(path)
        if why is None:
            _chosen[key] = path
        else:
            alt = _private_temp(tag)
            note(f"{what} {path} cannot be written ({why}); using {alt} for this run")
            _chosen[key] = alt
    return _chosen[key]


def chosen(path, tag: str):
    """The folder `usable(path, ..., tag)` returned in this process, None before it was asked."""
    return _chosen.get((str(Path(path)), tag))
