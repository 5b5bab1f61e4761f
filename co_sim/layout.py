"""Layout of a run's record: which column holds which signal, and the Gauss-Seidel order.

A record row holds `time`, then the Real outputs of the plant and of the other
components (in stepping order), then their Boolean and Integer outputs, then
the Real inputs of the other components and of the plant. Each component's
linked outputs come first, in connection order, so that a connection is a copy
of a contiguous block of columns.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .fmu import SimulationError
from .system import Component, System


@dataclass
class CompLayout:
    """Where one component's signals live in a record row (column indices)."""
    name: str
    r_out: list[str]
    bools: list[str]
    ints: list[str]
    r_in: list[str]
    c_out: int = 0
    c_disc: int = 0
    c_in: int = 0
    # (dst input column, src output column, src component) for each connection into this component
    feeds: list[tuple[int, int, str]] = field(default_factory=list)


@dataclass
class Layout:
    names: list[str]
    comps: dict[str, CompLayout]
    order: list[str]          # stepping order of the components other than the plant

    def col(self, name: str) -> int:
        return self.names.index(name)


def changed_params(comp: Component, values: dict[str, object]) -> dict[str, object]:
    """The values that differ from the FMU's start values (only those are set)."""
    out = {}
    starts = comp.starts
    for name, value in values.items():
        start = starts[name]
        if type(value) is type(start):     # already the start's Python type: a plain comparison
            if value != start:
                out[name] = value
            continue
        typ = comp.variables[name].type
        if typ == "Real":
            same = start is not None and start == float(value)
        elif typ in ("Integer", "Enumeration"):
            same = start is not None and start == int(value)
        elif typ == "Boolean":
            same = start is not None and start == bool(value)
        else:
            same = start == value
        if not same:
            out[name] = value
    return out


def layout(system: System) -> Layout:
    """Columns of the record and the Gauss-Seidel order: the plant's outputs at t_k first, then the
    other components in the order of the signal flow between them, then the plant's step."""
    names_c = set(system.components)
    if "plant" not in names_c:
        raise SimulationError(f"{system.path}: the master needs a component 'plant' (the vehicle); this system "
                              f"has {', '.join(sorted(names_c))}")
    for k in system.links:
        for c, v in ((k.src, k.src_var), (k.dst, k.dst_var)):
            sv = system.components[c].variables[v]
            if sv.type != "Real":
                raise SimulationError(f"{system.path}: connection {k.src}.{k.src_var} -> {k.dst}.{k.dst_var} is "
                                      f"not Real ({c}.{v} is {sv.type}); the master connects Real signals only")
        if system.components[k.src].variables[k.src_var].causality != "output" or \
                system.components[k.dst].variables[k.dst_var].causality != "input":
            raise SimulationError(f"{system.path}: connection {k.src}.{k.src_var} -> {k.dst}.{k.dst_var} is not "
                                  "output -> input")
    dsts = [(k.dst, k.dst_var) for k in system.links]
    if len(set(dsts)) != len(dsts):
        raise SimulationError(f"{system.path}: an input is driven by two connections")
    # order of the non-plant components: topological along their connections (SSD order otherwise)
    rest = [n for n in system.components if n != "plant"]
    deps = {n: {k.src for k in system.links if k.dst == n and k.src not in ("plant", n)} for n in rest}
    order: list[str] = []
    while len(order) < len(rest):
        ready = [n for n in rest if n not in order and deps[n] <= set(order)]
        if not ready:
            cyc = sorted(n for n in rest if n not in order)
            raise SimulationError(f"{system.path}: the connections between {', '.join(cyc)} form a loop; the "
                                  "master steps the components one after another along the signal flow")
        order.append(ready[0])
    comps: dict[str, CompLayout] = {}
    for n in ["plant", *order]:
        mv = system.components[n].md.modelVariables
        # linked outputs first, in connection order, so that each connection block is contiguous
        linked_out = list(dict.fromkeys(k.src_var for k in system.links if k.src == n))
        r_out = linked_out + [v.name for v in mv if v.causality == "output" and v.type == "Real"
                              and v.name not in linked_out]
        comps[n] = CompLayout(n, r_out,
                         [v.name for v in mv if v.causality == "output" and v.type == "Boolean"],
                         [v.name for v in mv if v.causality == "output" and v.type == "Integer"],
                         [v.name for v in mv if v.causality == "input" and v.type == "Real"])
    col = 1
    for n in ["plant", *order]:
        comps[n].c_out = col
        col += len(comps[n].r_out)
    for n in ["plant", *order]:
        comps[n].c_disc = col
        col += len(comps[n].bools) + len(comps[n].ints)
    src_rank = {n: i for i, n in enumerate(["plant", *order])}
    for n in [*order, "plant"]:
        c = comps[n]
        inc = {k.dst_var: k for k in system.links if k.dst == n}
        linked = sorted(inc, key=lambda v: (src_rank[inc[v].src], comps[inc[v].src].r_out.index(inc[v].src_var)))
        c.r_in = linked + [v for v in c.r_in if v not in inc]
        c.c_in = col
        col += len(c.r_in)
        c.feeds = [(c.c_in + i, comps[inc[v].src].c_out + comps[inc[v].src].r_out.index(inc[v].src_var), inc[v].src)
                   for i, v in enumerate(linked)]
    names = ["time"]
    for n in ["plant", *order]:
        names += [f"{n}.{v}" for v in comps[n].r_out]
    for n in ["plant", *order]:
        names += [f"{n}.{v}" for v in comps[n].bools + comps[n].ints]
    for n in [*order, "plant"]:
        names += [f"{n}.{v}" for v in comps[n].r_in]
    if len(set(names)) != len(names) or len(names) != col:
        raise SimulationError("duplicate result column names")
    return Layout(names, comps, order)


def copy_runs(feeds: list[tuple[int, int, str]]) -> list[tuple[int, int, int, str]]:
    """Connection copies merged into contiguous blocks: (dst column, src column, columns, src component)."""
    out: list[list] = []
    for dst, src, comp in sorted(feeds):
        if out and out[-1][3] == comp and dst == out[-1][0] + out[-1][2] and src == out[-1][1] + out[-1][2]:
            out[-1][2] += 1
        else:
            out.append([dst, src, 1, comp])
    return [(d, s_, n, c) for d, s_, n, c in out]
