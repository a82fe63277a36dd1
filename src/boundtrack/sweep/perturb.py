"""Model perturbations and sensor effects of a sweep member.

- :func:`perturbed_robot`: a copy of the nominal arm whose link masses and rotational inertias
  (about each link's centre of mass) are scaled by ``1 + error``, whose viscous friction F_v is
  scaled the same way per joint, and which may carry a payload at the tool: a point mass (or a
  solid sphere of ``payload_radius``) added to the inertia of the tool frame's parent joint at the
  frame's placement. Effort limits stay the nominal ones.
- :meth:`boundtrack.sweep.evaluate.Context.models`: the (plant, believed) pair of a member: by
  default the plant carries the errors and the payload and the controller believes the nominal
  model; with
  ``[setup] model_error = "controller"`` the controller believes the perturbed masses, inertias and
  friction while the plant is nominal (the payload is always the plant's, unknown to the
  controller).
- :class:`Encoder`: what the controller reads instead of q: quantized to ``2 pi / counts``
  [rad] and with Gaussian noise of standard deviation ``noise`` [rad], seeded per member.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .._checks import joint_vector
from ..errors import ConfigError, closest
from ..model.load import robot_from_model
from ..model.robot import Robot, frame_id
from ..sim.measure import Encoder  # noqa: F401 (the sweep's encoder members)

#: Frames tried, in order, as the tool when [setup] payload_frame is not given.
TOOL_FRAMES = ("tool0", "tool", "ee_link")


def moving_links(robot: Robot) -> list[str]:
    """One name per joint's body (the first BODY frame on each joint), in joint order."""
    model = robot.model
    names = []
    for jid in range(1, model.njoints):
        body = next(
            (f.name for f in model.frames if f.parentJoint == jid and f.type == pin.FrameType.BODY),
            model.names[jid],
        )
        names.append(body)
    return names


def tool_frame(robot: Robot, name: str | None = None) -> int:
    """Id of the payload frame: ``name``, else the first of :data:`TOOL_FRAMES`, else the last
    body."""
    model = robot.model
    if name is not None:
        found = frame_id(model, name)
        if found is None:
            bodies = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
            guess = closest(name, [f.name for f in model.frames])
            raise ConfigError(
                f"[setup] payload_frame: robot {robot.name} has no frame {name!r}"
                + (f"; did you mean {guess!r}? " if guess else "; ") + "bodies: "
                + ", ".join(bodies)
            )
        return found
    for cand in TOOL_FRAMES:
        found = frame_id(model, cand)
        if found is not None:
            return found
    bodies = [i for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY]
    return int(max(bodies, key=lambda i: (model.frames[i].parentJoint, i)))


def perturbed_robot(
    nominal: Robot,
    mass_error: np.ndarray | float = 0.0,
    inertia_error: np.ndarray | float = 0.0,
    friction_error: np.ndarray | float = 0.0,
    payload: float = 0.0,
    payload_frame: str | None = None,
    payload_radius: float = 0.0,
    name: str | None = None,
) -> Robot:
    """A copy of ``nominal`` with scaled link inertias and friction and an optional payload.

    ``mass_error``, ``inertia_error`` are relative (0.2 = +20 %), per moving link or one for all;
    ``friction_error`` per joint; ``payload`` [kg] at the tool frame, ``payload_radius`` [m].
    """
    fm = _factors(nominal, mass_error, "mass_error", per_link=True)
    fi = _factors(nominal, inertia_error, "inertia_error", per_link=True)
    ff = _factors(nominal, friction_error, "friction_error", per_link=False)
    model = pin.Model(nominal.model)
    for jid in range(1, model.njoints):
        inertia = model.inertias[jid]
        model.inertias[jid] = pin.Inertia(
            inertia.mass * fm[jid - 1], inertia.lever.copy(), inertia.inertia * fi[jid - 1]
        )
    if payload > 0:
        fid = tool_frame(nominal, payload_frame)
        frame = model.frames[fid]
        if payload_radius > 0:
            body = pin.Inertia.FromSphere(payload, payload_radius)
        else:
            body = pin.Inertia(payload, np.zeros(3), np.zeros((3, 3)))
        model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + frame.placement.act(
            body
        )
    return robot_from_model(
        model,
        name=name or nominal.name,
        source=nominal.source,
        effort_limit=nominal.effort_limit.copy(),
        friction=nominal.friction * ff,
        package_dirs=nominal.package_dirs,
        locked_joints=nominal.locked_joints,
    )


def _factors(nominal: Robot, error: object, what: str, per_link: bool) -> np.ndarray:
    """1 + ``error`` per moving link (or per joint), each relative error checked > -1."""
    names = moving_links(nominal) if per_link else nominal.joint_names
    err = joint_vector(
        error, names, what, "", lower=-1.0, strict=True, error=ConfigError,
        noun="moving link" if per_link else "joint", why=" (-100 %): it is a relative error",
    )
    return 1.0 + err
