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

__all__ = ["FULL", "Output", "Plan", "Stage", "build_plan"]

RECOMPUTE_LIMIT = 32
FULL = 1 << 30  # margin meaning "the whole map"
ARRAY_KINDS = ("input", "eager")


@dataclass
class Output:
    """One item a traced function returns.

    Parameters
    ----------
    kind : {"field", "number", "value"}
        A traced Field, a traced number, or a plain value returned as it is.
    node : Node, optional
        The traced node of a field or number.
    scale : ValueScale, optional
        The value scale of a field.
    value : object, optional
        The plain value (``kind="value"``).

    Examples
    --------
    >>> Output("value", value=3).kind
    'value'
    """

    kind: str  # "field", "number" or "value" (a plain value the function returned)
    node: Node | None = None
    scale: object = None
    value: object = None


@dataclass
class Stage:
    """What one kernel computes: outputs, scratch buffers and reduction partials.

    Parameters
    ----------
    index : int
        The stage's level (kernels run in level order).
    outputs : list, optional
        ``(output position, node)`` pairs stored here.
    scratch : list, optional
        Nodes stored to scratch buffers here.
    reductions : list, optional
        ``reduce`` nodes whose per-row partials are accumulated here.

    Examples
    --------
    >>> Stage(0)
    Stage(index=0, outputs=[], scratch=[], reductions=[])
    """

    index: int
    outputs: list = field(default_factory=list)  # (output position, node)
    scratch: list = field(default_factory=list)  # nodes stored to scratch buffers
    reductions: list = field(default_factory=list)  # reduce nodes accumulated here


@dataclass
class Plan:
    """The stages of a traced graph and the order in which everything runs.

    Parameters
    ----------
    nodes : list of Node
        The graph's nodes in creation (topological) order.
    outputs : list of Output
        What the function returns.
    n_inputs, n_params : int
        Number of Field and number arguments.
    scratch : set of int
        Ids of the materialised intermediates.
    level0 : dict
        Node id -> earliest stage in which a field node can be evaluated at its own cell.
    avail : dict
        Node id -> stage from which a number node's value exists.
    stages : list of Stage
        One per level (possibly empty).
    steps : list of tuple
        Execution order: ``("number", node)``, ``("eager", node)``, ``("kernel", k)``,
        ``("reduce", node)``.
    live : set of int, optional
        Ids of the nodes the outputs depend on.
    full_margin : set of int, optional
        Scratch computed over the whole map (arguments of eager operators).

    Examples
    --------
    >>> from maplang import Field, Grid
    >>> from maplang.compile.trace import trace
    >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
    >>> graph, outputs, _ = trace(lambda a, b: a * b + 1.0, [x], [2.0],
    ...                           {"a": ("F", 0), "b": ("N", 0)})
    >>> plan = build_plan(graph, outputs, 1, 1)
    >>> len(plan.stages), [what for what, _ in plan.steps]
    (1, ['number', 'kernel'])
    """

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
        """Is ``node`` read from an array (input, eager result, earlier scratch) here?

        Parameters
        ----------
        node : Node
            A field node.
        stage : int
            The stage reading it.
        off : tuple of int
            The ``(row, column)`` offset of the read.

        Returns
        -------
        bool
            True for inputs and eager results; for a scratch node, True when it is read at
            another cell or from a later stage than its own; else False (inline code).

        Examples
        --------
        >>> from maplang import Field, Grid
        >>> from maplang.compile.trace import trace
        >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
        >>> graph, outputs, _ = trace(lambda a, b: a * b + 1.0, [x], [2.0],
        ...                           {"a": ("F", 0), "b": ("N", 0)})
        >>> plan = build_plan(graph, outputs, 1, 1)
        >>> plan.is_array(graph.nodes[0], 0, (0, 0)), plan.is_array(outputs[0].node, 0, (0, 0))
        (True, False)
        """
        if node.kind in ARRAY_KINDS:
            return True
        if node.id in self.scratch:
            return off != (0, 0) or self.level0[node.id] < stage
        return False


def _field_deps(n: Node):
    return [d for d in n.args if d.is_field]


def build_plan(graph, outputs: list[Output], n_inputs: int, n_params: int) -> Plan:
    """Decide what is inlined and what materialised, and the stages (rules above).

    Parameters
    ----------
    graph : Graph
        The traced graph (:func:`~maplang.compile.trace.trace`).
    outputs : list of Output
        What the traced function returns.
    n_inputs, n_params : int
        Number of Field and number arguments.

    Returns
    -------
    Plan
        Stages, scratch buffers and the execution order.

    Examples
    --------
    A 3x3 focal operator reads an array, so its argument is materialised in stage 0 and
    the slope computed in stage 1:

    >>> from maplang import Field, Grid, slope
    >>> from maplang.compile.trace import trace
    >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
    >>> graph, outputs, _ = trace(lambda a: slope(a * 2.0), [x], [], {"a": ("F", 0)})
    >>> plan = build_plan(graph, outputs, 1, 0)
    >>> [n.kind for n in graph.nodes if n.id in plan.scratch], len(plan.stages)
    (['call'], 2)
    """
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
