"""Every public function, class and method of maplang has a numpydoc docstring with the
sections it needs (Parameters, Returns or Yields, Examples), checked by numpydoc's validator.

Modules listed in ``NOT_YET`` are not held to this yet (their public helpers lack sections).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import maplang

validate = pytest.importorskip("numpydoc.validate").validate

# GL08 no docstring, PR01 a parameter not documented, RT01 no Returns, YD01 no Yields,
# EX01 no Examples (PR02 is left out: exception classes take *args)
CHECKS = {"GL08", "PR01", "RT01", "YD01", "EX01"}
NOT_YET = ("maplang.compile", "maplang.runout", "maplang.ops.shallow_flow", "maplang.ops.focal")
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
    mod = importlib.import_module(modname)
    for name, obj in vars(mod).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != modname:
            continue
        if inspect.isclass(obj):
            yield f"{modname}.{name}"
            for attr, member in vars(obj).items():
                if attr.startswith("_"):
                    continue
                if isinstance(member, staticmethod | classmethod):
                    member = member.__func__
                if isinstance(member, property):
                    member = member.fget
                if inspect.isfunction(member):
                    yield f"{modname}.{name}.{attr}"
        elif inspect.isfunction(obj) or hasattr(obj, "py_func"):  # plain or Numba-compiled
            yield f"{modname}.{name}"


def test_public_api_has_numpydoc_sections():
    missing = []
    names = [q for m in _modules() for q in _public(m)]
    assert len(names) > 300  # the walk found the API, not an empty list
    for qual in names:
        codes = {code for code, _ in validate(qual)["errors"]} & CHECKS
        codes -= SIGNATURE_NOT_OURS.get(qual, set())
        if codes:
            missing.append(f"{qual}: {' '.join(sorted(codes))}")
    assert not missing, "docstrings lacking numpydoc sections:\n" + "\n".join(missing)


def _summary_only(x):
    """Only a summary line."""
    return x


def test_the_check_sees_a_missing_section():
    """The validator flags what the test above relies on it to flag."""
    codes = {code for code, _ in validate("tests.test_docstrings._summary_only")["errors"]}
    assert {"PR01", "RT01", "EX01"} <= codes
    codes = {code for code, _ in validate("tests.test_docstrings._modules")["errors"]}
    assert "GL08" in codes
