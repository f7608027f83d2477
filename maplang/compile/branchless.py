"""Branch-free cell code: conditionals of the generated kernels become LLVM selects.

The inlined scalar kernels and the bounds-checked neighbour reads are full of conditionals
(``x if c else y`` and small ``if``/``else`` statements assigning one value). As Python
branches every one is a basic block (so is each short-circuit ``and``/``or``), and Numba's SSA
reconstruction and type inference grow faster than linearly with the number of blocks: a
runout sub-step of a few thousand lines takes more than ten minutes to compile (or hits
Python's recursion limit). Written as ``_sel(c, a, b)`` (an intrinsic that emits one ``select``
instruction) and ``&``/``|`` of booleans, the cell code is one straight block that compiles in
seconds and that LLVM can vectorise.

Both operands of a select are evaluated. That is safe here: the operands are arithmetic on
values already in registers (IEEE arithmetic under ``error_model='numpy'`` never traps), and
the bounds-checked code reads neighbours through clamped indices (the value of an off-map
read is discarded by the select that applies the shift's fill). ``if`` statements that do
anything else (stores, reductions into arrays) stay branches.
"""

from __future__ import annotations

import ast
import functools
import itertools

from numba.core import errors, types
from numba.extending import intrinsic

__all__ = ["select", "branchless"]


@intrinsic
def select(typingctx, cond, a, b):
    """``a if cond else b`` with both operands evaluated: one LLVM ``select``."""
    ta, tb = types.unliteral(a), types.unliteral(b)
    rt = ta if ta == tb else typingctx.unify_types(ta, tb)
    if rt is None or not isinstance(rt, types.Number | types.Boolean):
        raise errors.TypingError(f"select: cannot unify {a} and {b}")

    def codegen(context, builder, sig, args):
        c, x, y = args
        pred = context.is_true(builder, sig.args[0], c)
        x = context.cast(builder, x, sig.args[1], sig.return_type)
        y = context.cast(builder, y, sig.args[2], sig.return_type)
        return builder.select(pred, x, y)

    return rt(cond, a, b), codegen


def _call(test, a, b):
    return ast.Call(func=ast.Name("_sel", ast.Load()), args=[test, a, b], keywords=[])


class _IfExp(ast.NodeTransformer):
    """Conditional expressions to selects; ``and``/``or`` of tests and chained comparisons
    to ``&``/``|`` of booleans (short-circuit evaluation is control flow too)."""

    def visit_IfExp(self, node):
        self.generic_visit(node)
        return _call(node.test, node.body, node.orelse)

    def visit_BoolOp(self, node):
        self.generic_visit(node)
        op = ast.BitAnd() if isinstance(node.op, ast.And) else ast.BitOr()
        out = node.values[0]
        for v in node.values[1:]:
            out = ast.BinOp(out, op, v)
        return out

    def visit_Compare(self, node):
        self.generic_visit(node)
        if len(node.ops) == 1:
            return node
        parts, left = [], node.left
        for op, right in zip(node.ops, node.comparators, strict=True):
            parts.append(ast.Compare(left, [op], [right]))
            left = right
        out = parts[0]
        for p in parts[1:]:
            out = ast.BinOp(out, ast.BitAnd(), p)
        return out


def _target(st):
    if isinstance(st, ast.Assign) and len(st.targets) == 1:
        t = st.targets[0]
        return t.id if isinstance(t, ast.Name) else None
    if isinstance(st, ast.AugAssign) and isinstance(st.target, ast.Name):
        return st.target.id
    return None


def _pure(stmts) -> bool:
    for st in stmts:
        if isinstance(st, ast.If):
            if not (_pure(st.body) and _pure(st.orelse)):
                return False
        elif _target(st) is None:
            return False
    return True


class _Renamer(ast.NodeTransformer):
    def __init__(self, names):
        self.names = names

    def visit_Name(self, node):
        if isinstance(node.ctx, ast.Load) and node.id in self.names:
            return ast.copy_location(ast.Name(self.names[node.id], ast.Load()), node)
        return node


class _Flattener:
    def __init__(self):
        self.ids = itertools.count()

    def block(self, stmts, defined: set) -> list:
        out = []
        for st in stmts:
            if isinstance(st, ast.If) and _pure([st]):
                out += self.convert(st, defined)
                continue
            if isinstance(st, ast.If):
                st.body = self.block(st.body, set(defined))
                st.orelse = self.block(st.orelse, set(defined))
            elif isinstance(st, ast.For | ast.While):
                st.body = self.block(st.body, set(defined))
            name = _target(st)
            if name is not None:
                defined.add(name)
            elif isinstance(st, ast.Assign):
                for t in st.targets:
                    defined.update(n.id for n in ast.walk(t) if isinstance(n, ast.Name))
            out.append(st)
        return out

    def branch(self, stmts, defined: set):
        """Assignments of one branch with fresh names; returns (statements, final names)."""
        names: dict = {}
        out = []
        for st in self.block(stmts, set(defined)):
            value = st.value
            if isinstance(st, ast.AugAssign):
                value = ast.BinOp(ast.Name(st.target.id, ast.Load()), st.op, value)
            value = _Renamer(names).visit(value)
            new = f"{_target(st)}_b{next(self.ids)}"
            out.append(ast.Assign([ast.Name(new, ast.Store())], value, lineno=0))
            names[_target(st)] = new
        return out, names

    def convert(self, st: ast.If, defined: set) -> list:
        cond = f"c_b{next(self.ids)}"
        out = [ast.Assign([ast.Name(cond, ast.Store())], st.test, lineno=0)]
        body, bnames = self.branch(st.body, defined)
        orelse, enames = self.branch(st.orelse, defined)
        out += body + orelse
        for v in sorted(set(bnames) | set(enames)):
            a = bnames.get(v, v if v in defined else None)
            b = enames.get(v, v if v in defined else None)
            a, b = a or b, b or a
            out.append(
                ast.Assign(
                    [ast.Name(v, ast.Store())],
                    _call(
                        ast.Name(cond, ast.Load()), ast.Name(a, ast.Load()), ast.Name(b, ast.Load())
                    ),
                    lineno=0,
                )
            )
            defined.add(v)
        return out


@functools.lru_cache(maxsize=32)  # a retrace for another grid gives the same source
def branchless(source: str, prefixes=("row_", "edge_")) -> str:
    r"""``source`` with the cell functions (names starting with ``prefixes``) branch-free.

    Conditional expressions become ``_sel(c, a, b)`` and ``if``/``else`` statements that only
    assign become assignments to fresh names and one ``_sel`` per assigned name; other
    functions are left as they are. The generated module imports :func:`select` as ``_sel``.

    Parameters
    ----------
    source : str
        Python source of a generated module.
    prefixes : tuple of str, optional
        Name prefixes of the cell functions to rewrite.

    Returns
    -------
    str
        The rewritten source.

    Examples
    --------
    >>> src = "def row_0(c, a):\n    if c > 0.0:\n        x = a\n    else:\n        x = 0.0\n"
    >>> print(branchless(src + "    return x\n"))
    def row_0(c, a):
        c_b0 = c > 0.0
        x_b1 = a
        x_b2 = 0.0
        x = _sel(c_b0, x_b1, x_b2)
        return x
    <BLANKLINE>
    """
    tree = ast.parse(source)
    for fn in tree.body:
        if isinstance(fn, ast.FunctionDef) and fn.name.startswith(prefixes):
            _IfExp().visit(fn)
            fn.body = _Flattener().block(fn.body, {a.arg for a in fn.args.args})
    ast.fix_missing_locations(tree)
    return ast.unparse(tree) + "\n"
