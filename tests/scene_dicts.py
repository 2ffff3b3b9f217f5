"""Scenes for tests, built from the few numbers a test cares about (schema version 1)."""

from rmpc_jax.scene import Scene


def make_scene(kind: str, robot: tuple, objects: list[dict], goal: tuple, workspace: tuple = ((-1.0, 1.0), (-1.0, 1.0)),
               tolerance: float = 0.05, target: int = 0, **robot_params) -> Scene:  # fmt: skip
    """A validated :class:`Scene`.

    Args:
      kind: the robot kind, ``"pusher"`` or ``"rccar"``.
      robot: ``(x, y, yaw)`` of the robot.
      objects: the scene's ``objects`` entries.
      goal: ``(x, y)`` of the goal.
      workspace: ``((x_lo, x_hi), (y_lo, y_hi))``.
      tolerance: the goal's success tolerance (m).
      target: the index of the target among ``objects``.
      **robot_params: robot parameters (fields of the kind's ``Params``).
    """
    x, y, yaw = robot
    return Scene.from_dict({
        "version": 1,
        "workspace": {"x": list(workspace[0]), "y": list(workspace[1])},
        "robot": {"kind": kind, "x": x, "y": y, "yaw": yaw, **robot_params},
        "objects": objects,
        "target": target,
        "goal": {"x": goal[0], "y": goal[1], "tolerance": tolerance},
    })  # fmt: skip
