"""From a traced graph to stages: what is inlined, what is materialised, what runs when.

Rules (docs/fused.md has the reader's version):

* Every live field node is evaluated inline in the kernel that needs it, at the cell offset
  at which it is needed (``shift`` adds its offset, so a shifted intermediate is recomputed at
  the neighbour cell), unless it is *materialised* into a scratch buffer:
  - the argument of a 3x3 focal operator (the cell functions read an array);
  - an argument of an operator with no fused form (``eager``), computed over the whole map;
  - an intermediate needed at k > 1 different offsets whose inline cost (operations in its
    inline sub-graph) times (k - 1) exceeds ``RECOMPUTE_LIMIT``.
* Levels: a materialised node computed in stage s can be read at its own cell in stage s
  (the value is still in a register) but at another cell only from stage s + 1 on. A map
  reduction accumulated in stage s gives its number from stage s + 1 on. An eager operator
  runs between kernels, after its arguments are complete. Each root (output, scratch store,
  reduction argument) is computed in the earliest stage its inputs allow; one kernel per
  non-empty stage.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .node import Node

RECOMPUTE_LIMIT = 32
FULL = 1 << 30  # margin meaning "the whole map"
ARRAY_KINDS = ("input", "eager")


@dataclass
class Output:
    kind: str  # "field", "number" or "value" (a plain value the function returned)
    node: Node | None = None
    scale: object = None
    value: object = None


@dataclass
class Stage:
    index: int
    outputs: list = field(default_factory=list)  # (output position, node)
    scratch: list = field(default_factory=list)  # nodes stored to scratch buffers
    reductions: list = field(default_factory=list)  # reduce nodes accumulated here


@dataclass
class Plan:
    nodes: list
    outputs: list
    n_inputs: int
    n_params: int
    scratch: set  # ids of materialised intermediates
    level0: dict  # id -> earliest stage a field node can be evaluated at its own cell
    avail: dict  # id -> stage from which a number node's value exists
    stages: list  # Stage per level (possibly empty)
    steps: list  # execution order: (what, node or stage index)
    live: set = field(default_factory=set)
    full_margin: set = field(default_factory=set)  # scratch computed over the whole map

    def is_array(self, node: Node, stage: int, off) -> bool:
        """Is ``node`` read from an array (input, eager result, earlier scratch) here?"""
        if node.kind in ARRAY_KINDS:
            return True
        if node.id in self.scratch:
            return off != (0, 0) or self.level0[node.id] < stage
        return False


def _field_deps(n: Node):
    return [d for d in n.args if d.is_field]


def build_plan(graph, outputs: list[Output], n_inputs: int, n_params: int) -> Plan:
    nodes = graph.nodes
    # -- live nodes --------------------------------------------------------------------------
    live = set()
    stack = [o.node for o in outputs if o.node is not None]
    while stack:
        n = stack.pop()
        if n.id in live:
            continue
        live.add(n.id)
        stack.extend(n.args)
    # -- forced materialisation ----------------------------------------------------------------
    scratch = set()
    full_margin = set()
    for n in nodes:
        if n.id not in live:
            continue
        if n.kind == "focal" and n.args[0].kind not in ARRAY_KINDS:
            scratch.add(n.args[0].id)
        if n.kind == "eager":
            for d in _field_deps(n):
                if d.kind not in ARRAY_KINDS:
                    scratch.add(d.id)
                    full_margin.add(d.id)
    # -- inline cost and offsets needed (reverse topological order) ------------------------------
    cost = {}
    for n in nodes:
        if n.is_field:
            deps = _field_deps(n)
            inline = [d for d in deps if d.kind not in ARRAY_KINDS and d.id not in scratch]
            cost[n.id] = min(1 + sum(cost[d.id] for d in inline), 1 << 20)
    need = {n.id: set() for n in nodes}
    for o in outputs:
        if o.kind == "field":
            need[o.node.id].add((0, 0))
    for n in reversed(nodes):
        if n.id not in live:
            continue
        if n.kind == "reduce":
            need[n.args[0].id].add((0, 0))
            continue
        if not n.is_field or n.kind in ARRAY_KINDS:
            continue
        offs = need[n.id]
        if not offs:
            continue
        if n.id not in scratch and (len(offs) - 1) * cost[n.id] > RECOMPUTE_LIMIT:
            scratch.add(n.id)
        base = {(0, 0)} if n.id in scratch else offs
        if n.kind == "shift":
            dr, dc = n.attrs["offset"]
            need[n.args[0].id].update((r + dr, c + dc) for r, c in base)
        elif n.kind == "focal":
            need[n.args[0].id].add((0, 0))
        else:
            for d in _field_deps(n):
                need[d.id].update(base)
    # -- levels ----------------------------------------------------------------------------------
    level0, level_off, avail = {}, {}, {}
    for n in nodes:
        if n.id not in live:
            continue
        if not n.is_field:
            if n.kind in ("param", "const", "runconst"):
                avail[n.id] = 0
            elif n.kind == "reduce":
                avail[n.id] = level0[n.args[0].id] + 1
            else:
                avail[n.id] = max((avail[d.id] for d in n.args), default=0)
            continue
        scal = [avail[d.id] for d in n.args if not d.is_field]
        if n.kind == "input":
            lv0 = lvo = 0
        elif n.kind == "eager":
            lv0 = lvo = max([level0[d.id] + 1 for d in _field_deps(n)] + scal + [0])
        elif n.kind in ("shift", "focal"):
            lv0 = lvo = level_off[n.args[0].id]
        else:
            deps = _field_deps(n)
            lv0 = max([level0[d.id] for d in deps] + scal + [0])
            lvo = max([level_off[d.id] for d in deps] + scal + [0])
        level0[n.id] = lv0
        level_off[n.id] = lv0 + 1 if n.id in scratch else lvo
    # -- stages and execution order --------------------------------------------------------------
    nlev = max([*level0.values(), *avail.values(), 0]) + 1
    stages = [Stage(k) for k in range(nlev)]
    for j, o in enumerate(outputs):
        if o.kind == "field":
            stages[level0[o.node.id]].outputs.append((j, o.node))
    for n in nodes:
        if n.id in scratch and n.id in live:
            stages[level0[n.id]].scratch.append(n)
        if n.kind == "reduce" and n.id in live:
            stages[level0[n.args[0].id]].reductions.append(n)
    steps = []
    for k in range(nlev):
        steps += [
            ("number", n) for n in nodes if n.id in live and n.kind == "pyfn" and avail[n.id] == k
        ]
        steps += [
            ("eager", n) for n in nodes if n.id in live and n.kind == "eager" and level0[n.id] == k
        ]
        st = stages[k]
        if st.outputs or st.scratch or st.reductions:
            steps.append(("kernel", k))
            steps += [("reduce", n) for n in st.reductions]
    return Plan(
        nodes, outputs, n_inputs, n_params, scratch, level0, avail, stages, steps, live, full_margin
    )
