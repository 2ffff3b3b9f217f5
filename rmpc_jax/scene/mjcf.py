"""MJCF of a scene: the MJX planning model and the free-joint C MuJoCo world.

Physics design of the planning model (MJX-friendly):

* Each object has planar joints (slide x, slide y, hinge z) and 5 DoF in the paper's
  sense: its SE(2) pose plus its discrete resting orientation. There is no floor contact
  to solve; table friction is Coulomb ``frictionloss``, so a pushed object stops when the
  push stops: ``mu m g * 0.6 r`` on the hinge and, by ``table_friction``, either

  - ``"axes"`` (the default): ``mu m g`` on each slide joint, a square friction limit
    (a sideways push meets the full ``mu m g`` across, whatever the object's speed along
    the push), or
  - ``"isotropic"``: the slides free, and :data:`FRICTION_DIRECTIONS` fixed tendons per
    object along directions ``pi i / n`` of the plane, each with ``mu m g pi / (2 n)``: the
    sum of their friction limits is a regular 2n-gon whose mean radius is ``mu m g``
    (within +-4 % of the Coulomb circle for n = 4), so that an object slides sideways
    under a diagonal push as on a real table (docs/results.md, "The planar model's table
    friction").
* Collision geoms are footprint prisms inside one horizontal slab (boxes, and vertical
  capsules for discs) and contacts are explicit ``<pair>`` elements: robot-object and
  object-object. Visual geoms never collide.
* ``qpos`` holds world poses directly. The compiled template model has every body at the
  origin and the pose only in ``qpos``, so scenes of one template differ only in ``qpos``
  and a few model values, and reuse the same compiled MJX functions.
* Solver settings and the timestep are the constants of :mod:`rmpc_jax.scene.arrays`.

The free world stands the objects on a floor plane with their 3D shapes. Each contact with
the floor takes the object's own friction (:data:`FREE_PRIORITY`), the friction the planar
model's ``frictionloss`` is built from.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from rmpc_jax import library
from rmpc_jax.constants import TABLE_FRICTIONS
from rmpc_jax.robots import CONTACT_HALF_HEIGHT, CONTACT_Z
from rmpc_jax.scene.arrays import (
    CONTACT_SOLREF,
    GRAVITY,
    LS_ITERATIONS,
    SOLVER_ITERATIONS,
    TIMESTEP,
)
from rmpc_jax.scene.parts import Object, geom_kind
from rmpc_jax.scene.schema import Scene

# Free world: MuJoCo combines the frictions of two geoms of equal priority by their maximum,
# and the floor's is 1, so without this every object would slide on the floor at friction 1
# whatever its own (and the perturbed world's +-30 % on it would do nothing). Objects and the
# robot outrank the floor: an object-floor contact takes the object's friction, and
# robot-object and object-object contacts the larger of the two, as the planar model's pairs.
FREE_PRIORITY = 1
FRICTION_DIRECTIONS = 4  # tendons per object of table_friction="isotropic"


def _fmt(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.ravel(v))


def _object_xml(name: str, o: Object, world: str, visual: bool, posed: bool,
                slide_friction: bool = True) -> tuple[str, str]:  # fmt: skip
    """Returns (asset xml, body xml) for one object (``slide_friction``: on its slides)."""
    shape, dims = o.shape_dims
    fp = o.footprint
    mass = o.resolved_mass
    mu = o.resolved_friction
    inertia = library.inertia_diag(shape, dims, mass)
    # Side rest: the object is turned 90 degrees about its x axis (y and z swap).
    rest_euler = "0 0 0" if o.rest == "upright" else f"{math.pi / 2:.9g} 0 0"
    if o.rest == "side":
        inertia = (inertia[0], inertia[2], inertia[1])
    asset = ""
    if shape in ("can", "bottle"):
        verts = (
            library.mesh_vertices(o.category)
            if o.category in library.LIBRARY
            else np.asarray(library.mesh_for(shape, dims).vertices)
        )
        asset = f'<mesh name="{name}_mesh" vertex="{_fmt(verts)}"/>\n'
    if shape == "box":
        vis = f'type="box" size="{_fmt(np.array(dims) / 2)}"'
    elif shape == "sphere":
        vis = f'type="sphere" size="{dims[0] / 2:.9g}"'
    else:
        vis = f'type="mesh" mesh="{name}_mesh"'
    rgba = "0.9 0.3 0.2 1" if name == "obj0" else "0.7 0.7 0.6 1"
    inert = f'<inertial pos="0 0 0" mass="{mass:.9g}" diaginertia="{_fmt(inertia)}"/>'
    z = fp.height / 2
    c, s = math.cos(o.yaw), math.sin(o.yaw)

    if world == "free":
        body = (
            f'<body name="{name}" pos="{o.x:.9g} {o.y:.9g} {z + 1e-4:.9g}" euler="0 0 {o.yaw:.9g}">\n'
            f'  <freejoint name="{name}_free"/>\n  {inert}\n'
            f'  <geom name="{name}_geom" {vis} euler="{rest_euler}" friction="{mu} 0.005 0.0001" '
            f'condim="4" priority="{FREE_PRIORITY}" solref="{CONTACT_SOLREF}" rgba="{rgba}"/>\n</body>\n'
        )
        return asset, body

    # Planar: slide axes are given in the yawed body frame so that they are world x and y.
    g = mass * GRAVITY
    fl_slide = mu * g if slide_friction else 0.0
    fl_hinge = mu * g * 0.6 * fp.radius
    jc = f'damping="{0.5 * mass:.6g}" solreffriction="{CONTACT_SOLREF}" armature="0"'
    zc = CONTACT_Z - z
    if not posed:
        o = dataclasses.replace(o, x=0.0, y=0.0, yaw=0.0)
        c, s = 1.0, 0.0
    if geom_kind(o) == "capsule":
        col = f'type="capsule" size="{fp.half[0]:.9g} {CONTACT_HALF_HEIGHT}"'
    elif geom_kind(o) == "box":
        col = f'type="box" size="{fp.half[0]:.9g} {fp.half[1]:.9g} {CONTACT_HALF_HEIGHT}"'
    elif geom_kind(o) == "cylinder":
        col = f'type="cylinder" size="{fp.half[0]:.9g} {CONTACT_HALF_HEIGHT}"'
    elif geom_kind(o) == "sphere":
        col = f'type="sphere" size="{fp.half[0]:.9g}"'
    else:
        col = f'type="mesh" mesh="{name}_mesh" euler="{rest_euler}"'
        zc = 0.0
    if not visual and geom_kind(o) != "mesh":
        # An unused mesh asset would still enter mjx.Model as static data, and scenes of one
        # template whose cans differ in category would then compile separately.
        asset = ""
    body = (
        f'<body name="{name}" pos="{o.x:.9g} {o.y:.9g} {z:.9g}" euler="0 0 {o.yaw:.9g}">\n'
        f'  <joint name="{name}_x" type="slide" axis="{c:.9g} {-s:.9g} 0" ref="{o.x:.9g}" '
        f'frictionloss="{fl_slide:.6g}" {jc}/>\n'
        f'  <joint name="{name}_y" type="slide" axis="{s:.9g} {c:.9g} 0" ref="{o.y:.9g}" '
        f'frictionloss="{fl_slide:.6g}" {jc}/>\n'
        f'  <joint name="{name}_yaw" type="hinge" axis="0 0 1" ref="{o.yaw:.9g}" '
        f'frictionloss="{fl_hinge:.6g}" {jc}/>\n'
        f"  {inert}\n"
        f'  <geom name="{name}_col" {col} pos="0 0 {zc:.9g}" contype="0" conaffinity="0" '
        f'group="3" rgba="{rgba}"/>\n'
    )
    if visual:
        body += (
            f'  <geom name="{name}_vis" {vis} euler="{rest_euler}" contype="0" conaffinity="0" '
            f'group="1" mass="0" rgba="{rgba}"/>\n'
        )
    body += "</body>\n"
    return asset, body


def scene_mjcf(
    scene: Scene,
    world: str = "planar",
    visual: bool = True,
    posed: bool = True,
    keyframe: bool = True,
    obstacle_pairs: bool = True,
    table_friction: str = "axes",
) -> str:
    """MJCF string of ``scene`` (loads in C MuJoCo and ``python -m mujoco.viewer``).

    :func:`~rmpc_jax.scene.compile_scene` builds its models from it.

    Args:
      scene: a validated scene.
      world: ``"planar"`` (objects on planar joints, footprint contacts: the MJX planning
        model) or ``"free"`` (objects on free joints standing on a floor with their full 3D
        shapes: a C MuJoCo world in which objects can tip).
      visual: include non-colliding visual geoms (meshes) in the planar model.
      posed: place bodies at their scene poses (so the default configuration shows the
        scene). ``posed=False`` builds the *template* model: every planar body at the
        origin, the pose only in ``qpos`` (keyframe ``init``). Both have the same dynamics;
        the template is what MJX compiles, because a yawed body with world slide axes
        changes the static sparsity of the mass matrix.
      keyframe: add the keyframe ``init`` holding the scene's qpos.
      obstacle_pairs: include the contact pairs between obstacles (those with the target
        stay either way).
      table_friction: the planar model's table friction, one of :data:`TABLE_FRICTIONS`
        (module docstring); the free world has a floor.
    """
    if world not in ("planar", "free"):
        raise ValueError(f"world: unknown {world!r}; known: planar, free")
    if table_friction not in TABLE_FRICTIONS:
        raise ValueError(f"table_friction: unknown {table_friction!r}; known: {', '.join(TABLE_FRICTIONS)}")
    iso = world == "planar" and table_friction == "isotropic"
    rk = scene.robot.kind_cls()
    rp = scene.robot.resolved_params()
    order = scene.compiled_order()
    assets, bodies, pairs = [], [], []
    for k, i in enumerate(order):
        a, b = _object_xml(f"obj{k}", scene.objects[i], world, visual, posed, not iso)
        assets.append(a)
        bodies.append(b)
    tendons = _friction_tendons(scene, order) if iso else ""
    ws = scene.workspace
    cx, cy = (ws.x[0] + ws.x[1]) / 2, (ws.y[0] + ws.y[1]) / 2
    hx, hy = (ws.x[1] - ws.x[0]) / 2, (ws.y[1] - ws.y[0]) / 2
    if world == "planar":
        n = len(order)
        frics = [scene.objects[i].resolved_friction for i in order]
        for rg in rk.collision_geoms():
            for k in range(n):
                mu = max(rp.friction, frics[k])
                pairs.append(
                    f'<pair geom1="{rg}" geom2="obj{k}_col" condim="3" friction="{mu} {mu}" '
                    f'solref="{CONTACT_SOLREF}"/>'
                )
        for a in range(n if obstacle_pairs else 1):  # slot 0 is the target
            for b in range(a + 1, n):
                mu = max(frics[a], frics[b])
                pairs.append(
                    f'<pair geom1="obj{a}_col" geom2="obj{b}_col" condim="3" friction="{mu} {mu}" '
                    f'solref="{CONTACT_SOLREF}"/>'
                )
        floor = (
            f'<geom name="table" type="plane" pos="{cx:.9g} {cy:.9g} 0" size="{hx:.9g} {hy:.9g} 0.01" '
            'contype="0" conaffinity="0" rgba="0.85 0.8 0.7 1"/>'
        )
        option = (
            f'<option timestep="{TIMESTEP}" integrator="implicitfast" solver="Newton" '
            f'iterations="{SOLVER_ITERATIONS}" ls_iterations="{LS_ITERATIONS}" cone="pyramidal">'
            '<flag gravity="disable"/></option>'
        )
    else:
        # The robot's bumper sits on slide joints above the floor: only contacts with objects.
        floor = (
            f'<geom name="table" type="plane" pos="{cx:.9g} {cy:.9g} 0" size="{hx + 1:.9g} {hy + 1:.9g} 0.01" '
            'friction="1 0.005 0.0001" rgba="0.85 0.8 0.7 1"/>'
        )
        option = (
            f'<option timestep="{TIMESTEP / 4}" integrator="implicitfast" solver="Newton" '
            'iterations="50" cone="elliptic"/>'
        )
    g = scene.goal
    r = scene.robot
    robot_xml = rk.mjcf_body(rp, r.x if posed else 0.0, r.y if posed else 0.0, r.yaw)
    if world == "free":
        # In the free world the bumper collides with every object (it floats 1 cm above the floor),
        # with its own friction, and outranks the floor as the objects do (FREE_PRIORITY).
        robot_xml = robot_xml.replace(
            'contype="0" conaffinity="0"',
            f'contype="1" conaffinity="1" priority="{FREE_PRIORITY}" friction="{rp.friction} 0.005 0.0001"',
        )
    contact = "<contact>\n" + "\n".join(pairs) + "\n</contact>\n" if pairs else ""
    # MJX keeps key_qpos as static metadata: a keyframe in the compiled model would make
    # every scene of a template recompile, so compile_scene leaves it out.
    key = f'<keyframe><key name="init" qpos="{_fmt(initial_qpos(scene, world))}"/></keyframe>\n'
    key = key if keyframe else ""
    return (
        '<mujoco model="rmpc_scene">\n'
        '<compiler angle="radian" autolimits="true"/>\n'
        f"{option}\n"
        '<visual><global offwidth="640" offheight="480"/></visual>\n'
        "<asset>\n" + "".join(assets) + "</asset>\n"
        "<worldbody>\n"
        f'<light pos="{cx:.9g} {cy:.9g} 2" dir="0 0 -1" directional="true"/>\n'
        f"{floor}\n"
        f'<site name="goal" type="cylinder" pos="{g.x:.9g} {g.y:.9g} 0.001" '
        f'size="{g.tolerance:.9g} 0.001" rgba="0.1 0.8 0.2 0.5"/>\n'
        + robot_xml
        + "".join(bodies)
        + "</worldbody>\n"
        + contact
        + tendons
        + "<actuator>\n"
        + rk.mjcf_actuators(rp)
        + "</actuator>\n"
        + key
        + "</mujoco>\n"
    )


def _friction_tendons(scene: Scene, order) -> str:
    """The ``<tendon>`` block of ``table_friction="isotropic"`` (module docstring)."""
    n = FRICTION_DIRECTIONS
    rows = []
    for k, i in enumerate(order):
        o = scene.objects[i]
        f = o.resolved_friction * o.resolved_mass * GRAVITY * math.pi / (2 * n)
        for j in range(n):
            a = math.pi * j / n
            rows.append(
                f'<fixed name="obj{k}_friction{j}" frictionloss="{f:.6g}" '
                f'solreffriction="{CONTACT_SOLREF}"><joint joint="obj{k}_x" coef="{math.cos(a):.9g}"/>'
                f'<joint joint="obj{k}_y" coef="{math.sin(a):.9g}"/></fixed>'
            )  # fmt: skip
    return "<tendon>\n" + "\n".join(rows) + "\n</tendon>\n"


def initial_qpos(scene: Scene, world: str = "planar") -> np.ndarray:
    """The scene's configuration as qpos (nq,), compiled order, for either world."""
    rk = scene.robot.kind_cls()
    r = scene.robot
    q = [[r.x, r.y, r.yaw][: rk.nq]]
    for i in scene.compiled_order():
        o = scene.objects[i]
        if world == "planar":
            q.append([o.x, o.y, o.yaw])
        else:
            z = o.footprint.height / 2 + 1e-4
            q.append([o.x, o.y, z, math.cos(o.yaw / 2), 0.0, 0.0, math.sin(o.yaw / 2)])
    return np.concatenate([np.asarray(v, np.float64) for v in q])
