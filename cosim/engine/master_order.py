"""The stepping orders of the master's slaves: Gauss-Seidel by direct feed-through, Jacobi
(functions first), and the order of the initialization sweeps (the rules are in
:mod:`cosim.engine.master`'s docstring)."""

from __future__ import annotations

from collections.abc import Sequence

from cosim.engine.system import System

__all__ = ["gauss_seidel_order", "initialization_order", "jacobi_order"]


def _loop_error(message: str) -> Exception:
    """An :class:`~cosim.engine.master.AlgebraicLoopError`: defined with the master's errors,
    imported when raised because the master imports this module."""
    from cosim.engine.master import AlgebraicLoopError

    return AlgebraicLoopError(message)


def _topological(nodes: list[str], edges: set[tuple[str, str]]) -> list[str] | None:
    """Kahn's algorithm, ties broken by the order of ``nodes``; None if there is a cycle."""
    indeg = dict.fromkeys(nodes, 0)
    for _, b in edges:
        indeg[b] += 1
    out, ready = [], [n for n in nodes if indeg[n] == 0]
    while ready:
        n = ready.pop(0)
        out.append(n)
        for a, b in sorted(edges, key=lambda e: nodes.index(e[1])):
            if a == n:
                indeg[b] -= 1
                if indeg[b] == 0:
                    ready.append(b)
                    ready.sort(key=nodes.index)
    return out if len(out) == len(nodes) else None


def _feedthrough_loop(system: System, feed: dict[str, dict[str, frozenset[str]]]) -> list[str]:
    """Variables of a directed cycle through connections and feed-through, or []."""
    graph: dict[str, list[str]] = {}
    for c in system.connections:
        graph.setdefault(f"{c.source}.{c.source_var}", []).append(f"{c.target}.{c.target_var}")
    for slave, outs in feed.items():
        for out, ins in outs.items():
            for i in ins:
                graph.setdefault(f"{slave}.{i}", []).append(f"{slave}.{out}")
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(v: str) -> list[str]:
        state[v] = 1
        stack.append(v)
        for w in graph.get(v, []):
            if state.get(w) == 1:
                return [*stack[stack.index(w):], w]
            if w not in state:
                found = visit(w)
                if found:
                    return found
        state[v] = 2
        stack.pop()
        return []

    for v in list(graph):
        if v not in state:
            found = visit(v)
            if found:
                return found
    return []


def gauss_seidel_order(system: System) -> list[str]:
    """The Gauss-Seidel stepping order of the system's slaves (see the module docstring)."""
    names = list(system.slaves)
    feed = {n: s.feedthrough() for n, s in system.slaves.items()}
    must, prefer = set(), []
    for c in system.connections:
        if c.source == c.target:
            continue
        if feed[c.source].get(c.source_var):
            must.add((c.source, c.target))
        else:
            prefer.append((c.target, c.source))
    if _topological(names, must) is None:
        loop = _feedthrough_loop(system, feed)
        if loop:
            raise _loop_error("algebraic loop through direct feed-through: "
                              + " -> ".join(loop))
        raise _loop_error("the feed-through connections admit no stepping order "
                          f"(between {sorted({a for a, _ in must})}); use jacobi or "
                          "give order=")
    edges = set(must)
    for edge in prefer:
        if _topological(names, edges | {edge}) is not None:
            edges.add(edge)
    order = _topological(names, edges)
    assert order is not None
    return order


def jacobi_order(system: System) -> list[str]:
    """The Jacobi order: the slaves as added, but the instantaneous ones (functions) first,
    each after the functions that feed it, so that their transfers come before those of their
    consumers (module docstring)."""
    names = list(system.slaves)
    functions = [n for n in names if system.slaves[n].instantaneous]
    edges = {(c.source, c.target) for c in system.connections
             if c.source in functions and c.target in functions and c.source != c.target}
    first = _topological(functions, edges)
    if first is None:
        loop = _feedthrough_loop(system, {n: system.slaves[n].feedthrough() for n in functions})
        raise _loop_error("functions feed each other in a loop: " + " -> ".join(loop))
    return first + [n for n in names if n not in functions]


def initialization_order(system: System, order: Sequence[str]) -> list[str]:
    """The order of the initialization sweeps: ``order`` rearranged so that a feed-through
    slave comes before the slaves it feeds (unchanged where ``order`` already does, or where
    an algebraic loop leaves no such order: the sweeps iterate it then)."""
    feed = {n: s.feedthrough() for n, s in system.slaves.items()}
    must = {(c.source, c.target) for c in system.connections
            if c.source != c.target and feed[c.source].get(c.source_var)}
    return _topological(list(order), must) or list(order)
