"""The rigid bodies and elastic elements of a gear train, and the check that they form a tree.

A body is a rigid part: a shaft, or one side of a torsionally flexible shaft segment. An element
is a mesh (joining two gears of different bodies) or a flexible segment (joining the two parts
of its shaft). Elements come in this order: every mesh in the order given, then the flexible
segments in shaft order; element 0 is mesh 1. The reduction needs a tree (elements = bodies - 1,
all connected): one rigid-body mode, no kinematic loop.
"""
from __future__ import annotations

from dataclasses import dataclass

from gearhbm.errors import ArgumentError


@dataclass(frozen=True)
class Element:
    """One elastic element: ``kind`` "mesh" or "shaft", the bodies and gears it joins, and the
    field of the train that declared it (for messages)."""

    kind: str
    body_a: int
    body_b: int
    gear_a: str
    gear_b: str
    field: str
    index: int                  # position in train.meshes or train.shafts


@dataclass(frozen=True)
class Topology:
    """Bodies (tuples of gear names), the body of each gear, and the elements."""

    bodies: tuple
    body_names: tuple
    body_of: dict
    elements: tuple

    @property
    def n_bodies(self) -> int:
        return len(self.bodies)

    @property
    def mesh_elements(self) -> tuple:
        return tuple(i for i, e in enumerate(self.elements) if e.kind == "mesh")

    @property
    def shaft_elements(self) -> tuple:
        return tuple(i for i, e in enumerate(self.elements) if e.kind == "shaft")


def build_topology(train) -> Topology:
    """Bodies and elements of a :class:`~gearhbm.model.train.GearTrain` (ArgumentError if it is no tree)."""
    bodies, names, body_of, segments = [], [], {}, []
    for j, shaft in enumerate(train.shafts):
        seg = shaft.segment()
        if seg is None:
            parts = [tuple(shaft.gears)]
        else:
            cut = max(shaft.gears.index(seg[0]), shaft.gears.index(seg[1]))
            parts = [tuple(shaft.gears[:cut]), tuple(shaft.gears[cut:])]
        first = len(bodies)
        for k, part in enumerate(parts):
            bodies.append(part)
            names.append(shaft.name if len(parts) == 1 else f"{shaft.name}[{k}]")
            for g in part:
                body_of[g] = len(bodies) - 1
        if seg is not None:
            segments.append((j, seg, first))
    elements = []
    for i, m in enumerate(train.meshes):
        a, b = m.gears
        if body_of[a] == body_of[b]:
            raise ArgumentError(f"train.meshes[{i}].gears", list(m.gears),
                                f"gears of different rigid bodies (both are on {names[body_of[a]]!r})")
        elements.append(Element("mesh", body_of[a], body_of[b], a, b, f"train.meshes[{i}].gears", i))
    for j, seg, first in segments:
        a, b = seg
        elements.append(Element("shaft", body_of[a], body_of[b], a, b, f"train.shafts[{j}].stiffness", j))
    _check_tree(len(bodies), names, elements, body_of[train.input_gear])
    return Topology(tuple(bodies), tuple(names), dict(body_of), tuple(elements))


def _check_tree(n: int, names, elements, root: int) -> None:
    """A loop names the element that closes it; a disconnected body names train.meshes."""
    parent = list(range(n))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for e in elements:
        ra, rb = find(e.body_a), find(e.body_b)
        if ra == rb:
            raise ArgumentError(e.field, [e.gear_a, e.gear_b], "an element that joins parts already joined: it closes "
                                "a kinematic loop, and the reduction needs a tree (elements = bodies - 1)")
        parent[ra] = rb
    loose = [names[i] for i in range(n) if find(i) != find(root)]
    if loose:
        raise ArgumentError("train.meshes", f"{len(elements)} element(s)", f"meshes that connect every shaft to the "
                            f"input gear's (not connected: {', '.join(loose)})")
