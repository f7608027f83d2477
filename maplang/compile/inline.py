"""Source-level inlining of the scalar kernels of :mod:`maplang.ops.local`.

Numba calls another jitted function through a pointer that LLVM cannot inline, and its own
``inline='always'`` (IR-level) makes large fused kernels take minutes to compile. So the
generated code contains each kernel's *own source*, read with :mod:`inspect` and rewritten
with :mod:`ast`: parameters replaced by the argument expressions, locals renamed apart,
``return`` turned into an assignment to the result (an ``if`` whose body returns gets the
rest of the function as its ``else``), and ``is_mv(x)`` / ``mv_of(x)`` replaced by the test
or sentinel for x's dtype. The law is the kernel's text, so eager and fused evaluation
perform the same operations (an edited kernel changes the generated source and its hash).
"""

from __future__ import annotations

import ast
import copy
import functools
import hashlib
import inspect
import textwrap

import numpy as np

from ..ops import _kernel, focal, local
from . import cells

__all__ = ["SOURCE_HASH", "inline_lines"]

_MV_TEST = {
    "f": "({x} != {x})",
    "int32": "({x} == np.int32(-2147483648))",
    "uint8": "({x} == np.uint8(255))",
}
_MV_VALUE = {"f": "np.nan", "int32": "np.int32(-2147483648)", "uint8": "np.uint8(255)"}


def _key(dtype) -> str:
    dtype = np.dtype(dtype)
    return "f" if dtype.kind == "f" else dtype.name


@functools.cache
def _parsed(name: str):
    src = textwrap.dedent(inspect.getsource(getattr(local, name)._py))
    fn = ast.parse(src).body[0]
    body = [
        s for s in fn.body if not (isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant))
    ]
    params = [a.arg for a in fn.args.args]
    assigned = sorted(
        {
            t.id
            for node in ast.walk(fn)
            for t in getattr(node, "targets", [])
            if isinstance(t, ast.Name)
        }
    )
    return params, assigned, body


class _Rewrite(ast.NodeTransformer):
    def __init__(self, subst, dtypes, assume_finite=False):
        self.subst, self.dtypes, self.assume_finite = subst, dtypes, assume_finite

    def visit_Name(self, node):
        if node.id in self.subst:
            return ast.copy_location(ast.parse(self.subst[node.id], mode="eval").body, node)
        return node

    def visit_Call(self, node):
        f = node.func
        if self.assume_finite and len(node.args) == 1:
            # the finite mode: no value is MV, and arithmetic is plain IEEE-754
            if isinstance(f, ast.Name) and f.id == "is_mv":
                return ast.Constant(False)
            if ast.unparse(f) == "math.isfinite":
                return ast.Constant(True)
        if isinstance(f, ast.Name) and f.id in ("is_mv", "mv_of") and len(node.args) == 1:
            arg = node.args[0]
            if isinstance(arg, ast.Name) and arg.id in self.dtypes:
                key = _key(self.dtypes[arg.id])
                x = ast.unparse(self.visit(arg))
                text = _MV_TEST[key].format(x=x) if f.id == "is_mv" else _MV_VALUE[key]
                return ast.parse(text, mode="eval").body
        self.generic_visit(node)
        return node

    def visit_IfExp(self, node):
        self.generic_visit(node)
        if isinstance(node.test, ast.Constant):  # decided by the finite mode
            return node.body if node.test.value else node.orelse
        return node


def _returns(stmts) -> bool:
    return bool(stmts) and isinstance(stmts[-1], ast.Return)


def inline_lines(
    name: str, args: list[str], dtypes: list, result: str, suffix: str, assume_finite=False
):
    """Source lines computing ``result = name(*args)`` from the kernel's own source.

    Parameters
    ----------
    name : str
        A scalar kernel of :mod:`maplang.ops.local` (``"_k_add"``, ``"_k_sqrt"``, ...).
    args : list of str
        Simple expressions (names or literals) for its parameters.
    dtypes : list
        Their NumPy dtypes (they pick the missing-value test and sentinel).
    result : str
        Name assigned the kernel's return value.
    suffix : str
        Appended to the kernel's local names so that two inlined calls do not clash.
    assume_finite : bool, optional
        The finite mode: ``is_mv(x)`` is ``False`` and ``math.isfinite(x)`` is ``True``
        (no value is MV; arithmetic is plain IEEE-754).

    Returns
    -------
    list of str
        Lines, not indented at depth 0 (an ``if`` nests its branches by four spaces).

    Examples
    --------
    >>> import numpy as np
    >>> for line in inline_lines("_k_add", ["x", "2.0"], [np.float64] * 2, "r", "0"):
    ...     print(line)
    r_0 = x + 2.0
    r = r_0 if math.isfinite(r_0) else np.nan
    """
    params, assigned, body = _parsed(name)
    subst = dict(zip(params, args, strict=True))
    subst.update({v: f"{v}_{suffix}" for v in assigned if v not in params})
    rw = _Rewrite(subst, dict(zip(params, dtypes, strict=True)), assume_finite)

    def block(stmts, depth):
        out = []
        pad = "    " * depth
        for i, st in enumerate(stmts):
            if isinstance(st, ast.Return):
                out.append(f"{pad}{result} = {ast.unparse(rw.visit(st.value))}")
                return out
            if isinstance(st, ast.If) and _returns(st.body):
                test = rw.visit(st.test)
                if isinstance(test, ast.Constant):  # a test the finite mode decided
                    return out + block(
                        (st.body if test.value else st.orelse) + stmts[i + 1 :], depth
                    )
                out.append(f"{pad}if {ast.unparse(test)}:")
                out += block(st.body, depth + 1)
                out.append(f"{pad}else:")
                out += block(st.orelse + stmts[i + 1 :], depth + 1)
                return out
            text = ast.unparse(rw.visit(st))
            out += [pad + line for line in text.splitlines()]
        return out

    return block([copy.deepcopy(s) for s in body], 0)


def _source_hash() -> str:
    h = hashlib.sha256()
    for mod in (local, focal, _kernel, cells):
        h.update(inspect.getsource(mod).encode())
    return h.hexdigest()[:16]


#: hash of the source the generated code depends on (kernels inlined, focal cells, MV rules)
SOURCE_HASH = _source_hash()
