"""Every public function, class and method of maplang has a numpydoc docstring with the
sections it needs (Parameters, Returns or Yields, Examples), checked by numpydoc's validator.

Modules under ``INTERNAL`` (the compiler's internals; its public API is what
``maplang.compile.__all__`` exports) must define ``__all__``, and it must hold every public
name another maplang module imports from them. Those names, and the public methods of classes
among them, need the full sections; every other public name there needs a docstring (GL08).
Everywhere else every public name needs the full sections. A module being written may be
listed in ``NOT_YET`` (not held to this yet); the list is empty.
"""

from __future__ import annotations

import ast
import functools
import importlib
import inspect
import pkgutil
from pathlib import Path

import pytest

import maplang

validate = pytest.importorskip("numpydoc.validate").validate

# GL08 no docstring, PR01 a parameter not documented, RT01 no Returns, YD01 no Yields,
# EX01 no Examples (PR02 is left out: exception classes take *args)
CHECKS = {"GL08", "PR01", "RT01", "YD01", "EX01"}
NOT_YET: tuple = ()
INTERNAL = ("maplang.compile.",)
# an Enum's signature is the Enum machinery's, not the class's
SIGNATURE_NOT_OURS = {"maplang.field.ValueScale": {"PR01"}}


def _modules():
    names = ["maplang", "maplang.__main__"]
    for m in pkgutil.walk_packages(maplang.__path__, "maplang."):
        last = m.name.rsplit(".", 1)[-1]
        if not last.startswith("_") and not m.name.startswith(NOT_YET):
            names.append(m.name)
    return names


def _public(modname):
    """Yield ``(qualified name, top-level name)`` of the public objects defined in a module."""
    mod = importlib.import_module(modname)
    for name, obj in vars(mod).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != modname:
            continue
        if inspect.isclass(obj):
            yield f"{modname}.{name}", name
            for attr, member in vars(obj).items():
                if attr.startswith("_"):
                    continue
                if isinstance(member, staticmethod | classmethod):
                    member = member.__func__
                if isinstance(member, property):
                    member = member.fget
                if inspect.isfunction(member):
                    yield f"{modname}.{name}.{attr}", name
        elif inspect.isfunction(obj) or hasattr(obj, "py_func"):  # plain or Numba-compiled
            yield f"{modname}.{name}", name


def _missing(modname, internal=False):
    """``"name: CODES"`` for each public name of ``modname`` lacking what it needs."""
    exported = None
    if internal:
        exported = getattr(importlib.import_module(modname), "__all__", None)
        if exported is None:
            return [f"{modname}: no __all__ (an internal module lists what it exports)"]
    missing = []
    for qual, top in _public(modname):
        codes = {code for code, _ in validate(qual)["errors"]}
        codes &= CHECKS if exported is None or top in exported else {"GL08"}
        codes -= SIGNATURE_NOT_OURS.get(qual, set())
        if codes:
            missing.append(f"{qual}: {' '.join(sorted(codes))}")
    return missing


@functools.cache
def _imports() -> dict:
    """Module name -> public names other maplang modules import from it (``from m import x``,
    or ``m.x`` where ``m`` was imported as a module), found by parsing maplang's source."""
    root = Path(maplang.__file__).parent
    files = {}
    for path in root.rglob("*.py"):
        parts = ("maplang", *path.relative_to(root).with_suffix("").parts)
        files[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    found: dict = {}
    for me, path in files.items():
        package = me.split(".") if path.name == "__init__.py" else me.split(".")[:-1]
        modules = {}  # local name -> module it refers to
        names = []  # (module, name) imported
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = package[: len(package) - node.level + 1] if node.level else []
                target = ".".join([*base, *([node.module] if node.module else [])])
                for a in node.names:
                    if f"{target}.{a.name}" in files:
                        modules[a.asname or a.name] = f"{target}.{a.name}"
                    else:
                        names.append((target, a.name))
            elif isinstance(node, ast.Import):
                modules.update({a.asname: a.name for a in node.names if a.asname})
            elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
                if node.value.id in modules:
                    names.append((modules[node.value.id], node.attr))
        for target, name in names:
            if target != me and target in files and not name.startswith("_"):
                found.setdefault(target, set()).add(name)
    return found


def test_internal_all_lists_what_other_modules_import():
    assert {"Node", "focal_node"} <= _imports()["maplang.compile.node"]  # the scan works
    assert "generate" in _imports()["maplang.compile.codegen"]
    unlisted = []
    for m in _modules():
        if m.startswith(INTERNAL):
            exported = set(getattr(importlib.import_module(m), "__all__", ()))
            unlisted += [f"{m}.{n}" for n in sorted(_imports().get(m, set()) - exported)]
    assert not unlisted, "imported by other modules but not in __all__:\n" + "\n".join(unlisted)


def test_public_api_has_numpydoc_sections():
    modules = _modules()
    n_names = sum(1 for m in modules for _ in _public(m))
    assert n_names > 300  # the walk found the API, not an empty list
    missing = [q for m in modules for q in _missing(m, m.startswith(INTERNAL))]
    assert not missing, "docstrings lacking numpydoc sections:\n" + "\n".join(missing)


def _summary_only(x):
    """Only a summary line."""
    return x


def _here(name: str) -> str:
    """``name`` in this test module's package (pytest imports it with or without ``tests.``)."""
    return ".".join([*__name__.split(".")[:-1], name])


def test_the_check_sees_a_missing_section():
    """The validator flags what the test above relies on it to flag."""
    codes = {code for code, _ in validate(f"{__name__}._summary_only")["errors"]}
    assert {"PR01", "RT01", "EX01"} <= codes
    codes = {code for code, _ in validate(f"{__name__}._undocumented")["errors"]}
    assert "GL08" in codes


def _undocumented():
    return None


def test_internal_rule_checks_what_all_exports():
    """In an internal module a name in ``__all__`` needs the full sections, any other public
    name a docstring; a module without ``__all__`` fails."""
    probe = _here("docstring_probe")
    assert sorted(_missing(probe, internal=True)) == [
        f"{probe}.Exported.method: EX01 PR01 RT01",
        f"{probe}.exported_summary_only: EX01 PR01 RT01",
        f"{probe}.helper_bare: GL08",
    ]
    # the same names held to the full rule: the documented helper now lacks its sections too
    assert f"{probe}.helper_with_summary: EX01 PR01 RT01" in _missing(probe)
    assert _missing(__name__, internal=True) == [
        f"{__name__}: no __all__ (an internal module lists what it exports)"
    ]
