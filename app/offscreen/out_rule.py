"""What an output may replace: the folder rule, outputs apart from inputs, no links (docs/contracts.md).

- **The folder rule.** Every folder clothlab writes carries a manifest, `.clothlab-manifest.json`: each
  file it wrote there (with its size and modification time) and each sub-folder. An existing folder is
  replaced as a whole only when it is empty or holds nothing but what its manifest lists, each file
  unchanged since; anything else (a file or folder it does not list, a changed file, no manifest) is
  refused before anything is removed. `write_manifest(folder)` lists a finished folder just before it is
  put in place; `note_file(path)` adds a file written later into a folder that has a manifest (bench,
  which writes files into a folder and removes nothing, refuses up front to write over a file of one of
  its names that the manifest does not list: `check_names`).
- **Apart from the inputs.** An output that is, holds or lies inside one of the command's inputs is
  refused (`check_apart`); paths are compared with every link resolved.
- **No links.** An output that is a symbolic link is refused: clothlab never replaces a link by a real
  file or folder (`check_not_link`).
"""
import json
import os
import re
import stat
from pathlib import Path

from clothlab.app.errors import UserError

MANIFEST = ".clothlab-manifest.json"
ABOUT = "what clothlab wrote in this folder; clothlab replaces the folder only while it holds nothing else"


def shown(name) -> str:
    """A path or name for a one-line message: bytes that are not UTF-8 as \\x escapes."""
    return os.fsencode(os.fspath(name)).decode("utf-8", "backslashreplace")


def _is_temporary(name) -> bool:
    from clothlab.app.offscreen.atomic import is_temporary

    return is_temporary(name)


def _walk(folder: Path):
    """(relative path with '/', lstat) of every entry under folder, parents first, visible names first; the
    top manifest and clothlab's temporaries left out. An unreadable sub-folder raises OSError."""
    stack = [""]
    while stack:
        rel_dir = stack.pop(0)
        names = sorted(os.listdir(folder / rel_dir) if rel_dir else os.listdir(folder),
                       key=lambda n: (n.startswith("."), n))      # a visible name is the example given
        for name in names:
            if _is_temporary(name) or (not rel_dir and name == MANIFEST):
                continue
            rel = f"{rel_dir}/{name}" if rel_dir else name
            st = os.lstat(folder / rel)
            yield rel, st
            if _kind(st) == "dir":
                stack.append(rel)


def _kind(st) -> str:
    if stat.S_ISLNK(st.st_mode):
        return "link"
    if stat.S_ISDIR(st.st_mode):
        return "dir"
    return "file" if stat.S_ISREG(st.st_mode) else "other"


def _stamp(st):
    return [int(st.st_size), int(st.st_mtime_ns)]


def read_manifest(folder):
    """-> (files {rel: [bytes, mtime_ns]}, folders {rel}) or None (missing, unreadable or not a manifest)."""
    try:
        m = json.loads((Path(folder) / MANIFEST).read_text(encoding="utf-8"))
        files, folders = m["files"], m["folders"]
        if not (isinstance(files, dict) and isinstance(folders, list)):
            return None
        files = {str(k): [int(v["bytes"]), int(v["mtime_ns"])] for k, v in files.items()}
        return files, {str(f) for f in folders}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


def _write(folder: Path, files: dict, folders):
    text = json.dumps({"written_by": "clothlab", "about": ABOUT, "folders": sorted(folders),
                       "files": {k: {"bytes": v[0], "mtime_ns": v[1]} for k, v in sorted(files.items())}},
                      indent=1) + "\n"
    from clothlab.app.offscreen.atomic import temp_name

    tmp = temp_name(folder / MANIFEST)
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, folder / MANIFEST)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_manifest(folder):
    """List everything in a finished folder output (files with size and modification time, sub-folders)."""
    folder = Path(folder)
    files, folders = {}, set()
    for rel, st in _walk(folder):
        kind = _kind(st)
        if kind == "dir":
            folders.add(rel)
        elif kind == "file":
            files[rel] = _stamp(st)
    _write(folder, files, folders)


def start_manifest(folder):
    """A folder that commands write files into (bench): a manifest listing nothing yet, when it has none."""
    folder = Path(folder)
    if read_manifest(folder) is None:
        _write(folder, {}, set())


def note_file(path):
    """After a file is renamed into place: list it in its folder's manifest, when that folder has one."""
    path = Path(os.path.abspath(os.fspath(path)))
    m = read_manifest(path.parent)
    if m is None:
        return
    files, folders = m
    st = os.lstat(path)
    if _kind(st) == "file":
        files[path.name] = _stamp(st)
        _write(path.parent, files, folders)


def foreign_entry(folder):
    """None where `folder` may be replaced as a whole (missing, empty, or holding only what its manifest
    lists, unchanged); else one line naming the first entry that is not clothlab's."""
    folder = Path(folder)
    try:
        entries = _walk(folder)
        first = next(entries, None)
    except FileNotFoundError:
        return None
    except OSError as e:
        return f"cannot be read ({os.strerror(e.errno) if e.errno else e})"
    if first is None:
        return None                                   # empty (or only a manifest / temporaries)
    m = read_manifest(folder)
    if m is None:
        return f"holds '{shown(first[0])}', which clothlab did not write (no clothlab manifest)"
    files, folders = m
    try:
        for rel, st in [first, *entries]:
            kind = _kind(st)
            if kind == "dir" and rel in folders:
                continue
            if kind == "file" and rel in files:
                if files[rel] != _stamp(st):
                    return f"holds '{shown(rel)}', changed since clothlab wrote it"
                continue
            return f"holds '{shown(rel)}', which clothlab did not write"
    except OSError as e:
        return f"cannot be read ({os.strerror(e.errno) if e.errno else e})"
    return None


def check_replaceable(path, flag="--out", shown_as=None):
    """The folder rule: refuse (one line) replacing a folder that holds anything clothlab did not write."""
    why = foreign_entry(path)
    if why:
        raise UserError(f"{flag} {shown(shown_as or path)}: {why}; clothlab replaces only a folder it wrote "
                        "(the folder rule): give a new or empty folder, or remove this one first")


def check_names(folder, pattern, flag="--out"):
    """A folder that files are written into (nothing removed): refuse when it holds an entry of a name the
    command writes (`pattern`, a regular expression) that its manifest does not list unchanged."""
    folder = Path(folder)
    try:
        names = sorted(os.listdir(folder))
    except (FileNotFoundError, NotADirectoryError):
        return
    m = read_manifest(folder)
    files = m[0] if m else {}
    for name in names:
        if re.match(pattern, name):
            st = os.lstat(folder / name)
            if _kind(st) != "file" or files.get(name) != _stamp(st):
                raise UserError(f"{flag} {shown(folder)}: holds '{shown(name)}', which clothlab did not write "
                                "there (or changed since) and would write over; give another folder or move it away")


def check_not_link(path, flag="--out", shown_as=None):
    p = os.path.abspath(os.fspath(path))
    if os.path.islink(p):
        raise UserError(f"{flag} {shown(shown_as or path)}: is a symbolic link; clothlab never replaces a link "
                        "(give the place it points to, or a new path)")


def _inside(a: str, b: str) -> bool:
    """a lies strictly inside b (both resolved)."""
    return a != b and os.path.commonpath([a, b]) == b


def check_apart(out, inputs, flag="--out", shown_as=None):
    """Refuse an output that is, holds or lies inside one of `inputs` ((label, path) pairs; None or a path
    that does not exist is skipped: it is refused where it is read)."""
    o = os.path.realpath(os.fspath(out))
    for label, inp in inputs:
        if inp is None or not os.path.lexists(os.fspath(inp)):
            continue
        i = os.path.realpath(os.fspath(inp))
        rel = "is" if o == i else "holds" if _inside(i, o) else "lies inside" if _inside(o, i) else None
        if rel:
            raise UserError(f"{flag} {shown(shown_as or out)}: {rel} the input {label} {shown(inp)}; give an "
                            "output place apart from the command's inputs")


def cache_input():
    """The material cache as an input (commands that may read the bundled materials)."""
    from clothlab.app.scene.bundled import cache_root

    return [("material cache", cache_root())]


def scene_file(name_or_path):
    """A scene's file from its name or path, or None where it is refused later (an unknown name)."""
    from clothlab.app.scene.config import scene_path

    try:
        return scene_path(name_or_path)
    except UserError:
        return None


def scene_inputs(scene):
    """A loaded scene's files: the scene file, its [cloth] mask, [terrain] height map, [render] material."""
    out = [("scene", getattr(scene, "path", None)),
           ("[cloth] mask", getattr(getattr(scene, "cloth", None), "mask", None))]
    out += [("[terrain] heightmap", c.source) for c in getattr(scene, "colliders", []) if getattr(c, "source", "")]
    m = ((getattr(scene, "raw", None) or {}).get("render") or {}).get("material")
    if isinstance(m, str) and m != "plain":
        p = Path(m)
        if not p.is_absolute() and scene.path is not None:
            p = Path(scene.path).parent / p
        out.append(("[render] material", p))
    return out
