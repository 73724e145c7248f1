"""Kinematics of a rigid gear train from its tooth counts: shaft speeds and mesh frequencies.

Speeds are exact Fractions relative to the input gear's body (speed 1), in one global sense of
rotation: across an external mesh the speed changes sign and scales by Z_a / Z_b, across an
internal mesh it keeps its sign; the two parts of a flexible shaft turn together in the rigid
mode. The frequency of a mesh is Z_a times the speed of gear a (= Z_b times that of gear b), so

    n_l = (mesh-l frequency) / (mesh-1 frequency)

is an exact Fraction of integer tooth counts. With gears 2 and 3 of the paper's train on one
shaft, n_2 = Z3 / Z2 (the paper prints n = Z2 / Z3; the two agree only for Z2 = Z3).
"""
from __future__ import annotations

from fractions import Fraction


def body_speeds(train, topology) -> tuple:
    """Rigid-mode speed of every body as a Fraction, the input gear's body turning at +1."""
    teeth = {g.name: int(g.teeth) for g in train.gears}
    kinds = {i: m.kind for i, m in enumerate(train.meshes)}
    speed = {topology.body_of[train.input_gear]: Fraction(1)}
    pending = list(topology.elements)
    while pending:                                   # a tree: every pass places at least one body
        rest = []
        for e in pending:
            if e.body_a in speed or e.body_b in speed:
                known, other = (e.body_a, e.body_b) if e.body_a in speed else (e.body_b, e.body_a)
                if e.kind == "shaft":
                    ratio = Fraction(1)
                else:
                    zk, zo = (teeth[e.gear_a], teeth[e.gear_b]) if known == e.body_a else (teeth[e.gear_b], teeth[e.gear_a])
                    ratio = Fraction(zk, zo) * (-1 if kinds[e.index] == "external" else 1)
                speed[other] = speed[known] * ratio
            else:
                rest.append(e)
        if len(rest) == len(pending):
            break
        pending = rest
    return tuple(speed[i] for i in range(topology.n_bodies))


def mesh_frequencies(train, topology) -> tuple:
    """Mesh frequency of every mesh, in teeth per radian of the input gear (exact Fractions)."""
    speeds = body_speeds(train, topology)
    teeth = {g.name: int(g.teeth) for g in train.gears}
    return tuple(teeth[e.gear_a] * abs(speeds[e.body_a]) for e in topology.elements if e.kind == "mesh")


def mesh_ratios(train, topology) -> tuple:
    """n_l = mesh-l frequency / mesh-1 frequency (n_1 = 1), exact Fractions."""
    freq = mesh_frequencies(train, topology)
    return tuple(f / freq[0] for f in freq)
