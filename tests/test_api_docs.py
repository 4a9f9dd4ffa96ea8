"""Every public name of the libraries (clothlab.sim, clothlab.render, clothlab.fit) and of the front door
(`import clothlab`) has a docstring, and every dataclass field is documented.

Public: a module-level class or function (Taichi kernels and funcs included) without a leading underscore, defined
in that module, and the methods and properties without a leading underscore that a public class defines. A
dataclass field is documented when its class docstring names it as a word (what `help()` shows); the docstring
dataclasses make up from the signature does not count.
"""
import dataclasses
import importlib
import inspect
import pkgutil
import re
import types

LIBRARIES = ("clothlab.sim", "clothlab.render", "clothlab.fit")


def _doc(obj):
    d = (inspect.getdoc(obj) or "").strip()
    if inspect.isclass(obj) and dataclasses.is_dataclass(obj) and d.startswith(obj.__name__ + "("):
        return ""                          # the signature dataclasses write where the class has no docstring
    return d


def _class_gaps(cls, where):
    out = []
    if dataclasses.is_dataclass(cls):
        doc = _doc(cls)
        out += [f"{where} field {f.name}" for f in dataclasses.fields(cls)
                if not f.name.startswith("_") and not re.search(rf"(?<![\w.]){re.escape(f.name)}(?!\w)", doc)]
    for name, v in vars(cls).items():
        if name.startswith("_"):
            continue
        fn = v.fget if isinstance(v, property) else getattr(v, "__func__", v)
        if (isinstance(v, property) or callable(fn)) and not _doc(fn):
            out.append(f"{where}.{name}")
    return out


def undocumented(obj, where):
    """What of one public class or function lacks a docstring (the object itself, its methods, its fields)."""
    out = [] if _doc(obj) else [where]
    if inspect.isclass(obj):
        out += _class_gaps(obj, where)
    return out


def module_gaps(mod):
    """The public names of one module that lack a docstring (module doc included)."""
    out = [] if (mod.__doc__ or "").strip() else [f"{mod.__name__} (module)"]
    for name, obj in vars(mod).items():
        if name.startswith("_") or not callable(obj) or getattr(obj, "__module__", None) != mod.__name__:
            continue
        out += undocumented(obj, f"{mod.__name__}.{name}")
    return out


def library_modules():
    for lib in LIBRARIES:
        pkg = importlib.import_module(lib)
        yield pkg
        for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            yield importlib.import_module(m.name)


def test_every_public_name_of_the_libraries_is_documented():
    mods = list(library_modules())
    assert len(mods) > 60                            # the walk found the libraries' modules
    gaps = [g for m in mods for g in module_gaps(m)]
    assert gaps == [], "undocumented: " + ", ".join(gaps)


def test_every_name_of_the_front_door_is_documented():
    import clothlab

    assert clothlab.__all__
    gaps = [g for name in clothlab.__all__ for g in undocumented(getattr(clothlab, name), f"clothlab.{name}")]
    assert gaps == [], "undocumented: " + ", ".join(gaps)


def test_the_check_finds_what_is_missing():
    """The checks above can fail: a module holding each kind of gap is reported, gap by gap."""
    mod = types.ModuleType("fake_lib", "A module with gaps.")

    def bare(x):
        return x

    def told(x):
        """Returns x."""
        return x

    @dataclasses.dataclass
    class NoDoc:
        a: int = 0

    @dataclasses.dataclass
    class HalfDoc:
        """Names alpha only (beta_x does not count)."""
        alpha: int = 0
        beta: int = 0

        def method(self):
            return self.alpha

        @property
        def prop(self):
            return self.beta

        def _private(self):
            return 0

    for name, obj in (("bare", bare), ("told", told), ("NoDoc", NoDoc), ("HalfDoc", HalfDoc)):
        obj.__module__ = mod.__name__
        setattr(mod, name, obj)
    mod._hidden = bare                                           # private: not public API
    assert sorted(module_gaps(mod)) == sorted(["fake_lib.bare", "fake_lib.NoDoc", "fake_lib.NoDoc field a",
                                               "fake_lib.HalfDoc field beta", "fake_lib.HalfDoc.method",
                                               "fake_lib.HalfDoc.prop"])
    assert module_gaps(types.ModuleType("empty")) == ["empty (module)"]
