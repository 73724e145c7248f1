"""Gear trains as topologies (:class:`~gearhbm.model.train.GearTrain` factories and TOML snippets).

* ``al-shyyab-kahraman-2005``: the paper's train (Table 1). The paper gives no tooth counts;
  Z = 80, 40, 40, 20 keep the radius ratios r1/r2 = r3/r4 = 2 of Table 1 and Z2 = Z3, so the
  derived mesh ratio Z3/Z2 is 1 like the paper's n = Z2/Z3 = 1 (the preset of
  ``al_shyyab_kahraman_2005`` keeps its ``mesh_ratio`` field as the paper defines it; the
  topology derives Z3/Z2 from the kinematics, see :meth:`GearTrain.mesh_ratios`).
* ``single-pair``: mesh 1 of that train alone (gears 1 and 2).
* ``three-stage-reducer``: four shafts, three spur stages of 3:1 (Z = 24/72 each, modules 3, 4,
  5 mm, 20 deg), steel disc gears of face widths 30, 40, 50 mm, mesh stiffnesses 3, 4, 5e8 N/m,
  contact ratios 1.65, 1.6, 1.55, half backlash 30, 40, 50 um, b_c = 40 um, 100 N m input.
  Mesh damping c = 2 zeta sqrt(k m) with zeta = 0.07 and m the equivalent mass of the two whole
  shafts a mesh joins (:func:`body_mesh_damping`; a ``damping_ratio`` of the isolated pair left
  meshes 2 and 3 at an effective 0.019, parametrically unstable over most of the range).
  Mesh ratios 1, 1/3, 1/9 (27:1 overall).
* ``three-stage-reducer-flexible``: the same with its second shaft torsionally flexible between
  its two gears (a 40 mm steel shaft, 100 mm long: 2.0e5 N m/rad, 1 N m s/rad). Its mesh damping
  keeps zeta = 0.07 on the rigid bodies the meshes now join (g2 and g3 are two bodies), so
  meshes 1 and 2 have less damping in N s/m than in the rigid reducer.
* ``pinion-two-gears``: a 24-tooth pinion (module 3 mm) driving gears of 72 and 48 teeth on
  two output shafts, each taking half the power (two meshes on one gear, both at n = 1).
"""
from __future__ import annotations

import math

from gearhbm.model.train import Gear, GearTrain, Mesh, Shaft

STEEL_DENSITY = 7850.0          # kg/m^3
PRESSURE_ANGLE = 20.0           # deg


def disc_inertia(teeth: int, module: float, face_width: float) -> float:
    """Polar inertia [kg m^2] of a solid steel disc of the gear's pitch radius Z m / 2."""
    r = teeth * module / 2
    return round(0.5 * STEEL_DENSITY * math.pi * face_width * r**4, 6)


def paper_train(**changes) -> GearTrain:
    """The two-mesh, three-shaft train of Al-shyyab & Kahraman 2005, Table 1, as a topology."""
    values = dict(
        gears=(Gear("g1", 80, 0.074, base_radius=0.10), Gear("g2", 40, 0.0046, base_radius=0.05),
               Gear("g3", 40, 0.0375, base_radius=0.10), Gear("g4", 20, 0.0023, base_radius=0.05)),
        shafts=(Shaft("input", ("g1",)), Shaft("counter", ("g2", "g3")), Shaft("output", ("g4",))),
        meshes=(Mesh(("g1", "g2"), 5e8, 30e-6, stiffness_harmonics=((0.3, 0.0),), damping=2721.0),
                Mesh(("g3", "g4"), 2.5e8, 30e-6, stiffness_harmonics=((0.3, 0.0),), damping=1360.0)),
        input_gear="g1", input_torque=100.0, output_gears=("g4",), characteristic_length=30e-6,
        label="Al-shyyab & Kahraman 2005, Table 1 (topology)")
    values.update(changes)
    return GearTrain(**values)


def single_pair(**changes) -> GearTrain:
    """Gears 1 and 2 of the paper's train alone: one mesh, two shafts."""
    values = dict(
        gears=(Gear("g1", 80, 0.074, base_radius=0.10), Gear("g2", 40, 0.0046, base_radius=0.05)),
        shafts=(Shaft("input", ("g1",)), Shaft("output", ("g2",))),
        meshes=(Mesh(("g1", "g2"), 5e8, 30e-6, stiffness_harmonics=((0.3, 0.0),), damping=2721.0),),
        input_gear="g1", input_torque=100.0, output_gears=("g2",), characteristic_length=30e-6,
        label="single gear pair (gears 1 and 2 of Table 1)")
    values.update(changes)
    return GearTrain(**values)


def _stage_gears():
    out = []
    for stage, (module, width) in enumerate(((3e-3, 0.03), (4e-3, 0.04), (5e-3, 0.05))):
        for k, z in enumerate((24, 72)):
            name = f"g{2 * stage + k + 1}"
            out.append(Gear(name, z, disc_inertia(z, module, width), module=module, pressure_angle=PRESSURE_ANGLE))
    return tuple(out)


def body_mesh_damping(stiffness: float, zeta: float, *sides) -> float:
    """Mesh damping c = 2 zeta sqrt(k m) [N s/m], m the equivalent mass of the two rigid bodies
    the mesh joins: 1 / m = sum r^2 / J over its two sides, ``sides`` = (base radius, inertia of
    the whole body) pairs. Unlike ``damping_ratio`` (the isolated pair), this is the damping ratio
    of the mesh with the inertia of every gear on its shafts."""
    mass = 1.0 / sum(r**2 / inertia for r, inertia in sides)
    return round(2 * zeta * math.sqrt(stiffness * mass), 1)


REDUCER_ZETA = 0.07


RIGID_BODIES = {"g1": ("g1",), "g2": ("g2", "g3"), "g3": ("g2", "g3"), "g4": ("g4", "g5"),
                "g5": ("g4", "g5"), "g6": ("g6",)}
FLEXIBLE_BODIES = {**RIGID_BODIES, "g2": ("g2",), "g3": ("g3",)}


def _reducer_meshes(body=RIGID_BODIES):
    gears = {g.name: g for g in _stage_gears()}
    out = []
    for s, (k, b, eps) in enumerate(((3e8, 30e-6, 1.65), (4e8, 40e-6, 1.6), (5e8, 50e-6, 1.55))):
        pair = (f"g{2 * s + 1}", f"g{2 * s + 2}")
        sides = [(gears[n].radius, sum(gears[m].inertia for m in body[n])) for n in pair]
        out.append(Mesh(pair, k, b, contact_ratio=eps, damping=body_mesh_damping(k, REDUCER_ZETA, *sides)))
    return tuple(out)


def three_stage_reducer(**changes) -> GearTrain:
    """A 27:1 three-stage spur reducer: four rigid shafts, three meshes."""
    values = dict(
        gears=_stage_gears(),
        shafts=(Shaft("input", ("g1",)), Shaft("second", ("g2", "g3")), Shaft("third", ("g4", "g5")),
                Shaft("output", ("g6",))),
        meshes=_reducer_meshes(),
        input_gear="g1", input_torque=100.0, output_gears=("g6",), characteristic_length=40e-6,
        label="three-stage reducer, 27:1")
    values.update(changes)
    return GearTrain(**values)


def three_stage_reducer_flexible(**changes) -> GearTrain:
    """The three-stage reducer with its second shaft torsionally flexible between g2 and g3."""
    values = dict(
        shafts=(Shaft("input", ("g1",)), Shaft("second", ("g2", "g3"), stiffness=2.0e5, damping=1.0),
                Shaft("third", ("g4", "g5")), Shaft("output", ("g6",))),
        meshes=_reducer_meshes(FLEXIBLE_BODIES),
        label="three-stage reducer, 27:1, flexible second shaft")
    values.update(changes)
    return three_stage_reducer(**values)


def pinion_two_gears(**changes) -> GearTrain:
    """A pinion driving two output gears (two meshes on one gear), half the power to each."""
    m = 3e-3
    values = dict(
        gears=(Gear("pinion", 24, disc_inertia(24, m, 0.03), module=m),
               Gear("left", 72, disc_inertia(72, m, 0.03), module=m),
               Gear("right", 48, disc_inertia(48, m, 0.03), module=m)),
        shafts=(Shaft("input", ("pinion",)), Shaft("left", ("left",)), Shaft("right", ("right",))),
        meshes=(Mesh(("pinion", "left"), 3e8, 30e-6, contact_ratio=1.65, damping_ratio=0.05),
                Mesh(("pinion", "right"), 3e8, 30e-6, contact_ratio=1.62, damping_ratio=0.05)),
        input_gear="pinion", input_torque=100.0, output_gears=("left", "right"), output_shares=(0.5, 0.5),
        characteristic_length=30e-6, label="pinion driving two gears")
    values.update(changes)
    return GearTrain(**values)


TRAINS = {
    "al-shyyab-kahraman-2005": paper_train,
    "single-pair": single_pair,
    "three-stage-reducer": three_stage_reducer,
    "three-stage-reducer-flexible": three_stage_reducer_flexible,
    "pinion-two-gears": pinion_two_gears,
}


def train_toml(train: GearTrain, section: str = "train") -> str:
    """The ``[train]`` study-file text of a train (what :meth:`GearTrain.from_dict` reads back)."""
    d = train.to_dict()
    lines = [f"[{section}]"]
    lines += [f"{k} = {_toml(v)}" for k, v in d.items() if k not in ("gears", "shafts", "meshes")]
    for part in ("gears", "shafts", "meshes"):
        for item in d[part]:
            lines += ["", f"[[{section}.{part}]]"] + [f"{k} = {_toml(v)}" for k, v in item.items()]
    return "\n".join(lines) + "\n"


def toml_snippet(name: str) -> str:
    """The ``[train]`` text of the named preset train."""
    return train_toml(TRAINS[name]())


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return str(v)
