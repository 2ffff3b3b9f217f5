"""Scenes: the JSON schema, validation, random scenes, MJCF and MJX compilation.

This package is the host-side half of the pipeline: everything that parses, checks,
builds MJCF or touches ``mujoco.MjModel`` / ``mjx.put_model`` lives here, so that the
jitted code in :mod:`rmpc_jax.physics.rollout` only ever sees arrays.

Modules, in the order data flows through them:

* ``parts``    – the parts of a scene: :class:`Workspace`, :class:`Robot`, :class:`Object`,
  :class:`Goal`;
* ``schema``   – :class:`Scene`, parsing and validation (JSON version 1), including
  :func:`check_mjx_pairs`, the contact pairs MJX can collide;
* ``geometry`` – planar footprint polygons, overlap and containment tests;
* ``random``   – :func:`random_scene` and the development / held-out seed policy;
* ``mjcf``     – :func:`scene_mjcf`, the MJCF of the MJX planning model and of the
  free-joint world;
* ``compile``  – :func:`compile_scene`: C MuJoCo, MJX and :class:`SceneArrays`, once per scene;
* ``arrays``   – :class:`SceneArrays` and the physics constants (imports only JAX, so the
  planners depend on it rather than on host code).
"""

from rmpc_jax.scene.arrays import (
    CONTACT_SOLREF,
    GRAVITY,
    LS_ITERATIONS,
    SOLVER_ITERATIONS,
    TIMESTEP,
    SceneArrays,
)
from rmpc_jax.scene.compile import IMPLS, WARP_WORLDS, CompiledScene, compile_scene, scene_arrays
from rmpc_jax.scene.geometry import OVERLAP_MARGIN, box_polygon, inside, overlap, polygon
from rmpc_jax.scene.mjcf import initial_qpos, scene_mjcf
from rmpc_jax.scene.parts import Goal, Object, Robot, Workspace, geom_kind
from rmpc_jax.scene.random import DEV_SEEDS, HELDOUT_SEED_START, HELDOUT_SEEDS, random_scene
from rmpc_jax.scene.schema import MAX_NESTING, SCHEMA_VERSION, Scene, check_mjx_pairs

__all__ = [
    "CONTACT_SOLREF",
    "DEV_SEEDS",
    "GRAVITY",
    "HELDOUT_SEEDS",
    "HELDOUT_SEED_START",
    "IMPLS",
    "LS_ITERATIONS",
    "MAX_NESTING",
    "OVERLAP_MARGIN",
    "SCHEMA_VERSION",
    "SOLVER_ITERATIONS",
    "TIMESTEP",
    "WARP_WORLDS",
    "CompiledScene",
    "Goal",
    "Object",
    "Robot",
    "Scene",
    "SceneArrays",
    "Workspace",
    "box_polygon",
    "check_mjx_pairs",
    "compile_scene",
    "geom_kind",
    "initial_qpos",
    "inside",
    "overlap",
    "polygon",
    "random_scene",
    "scene_arrays",
    "scene_mjcf",
]
