"""The same planar chain as an `ArmModel`, built as a Pinocchio model: the dynamics oracle.

Shared by ``test_dynamics_oracle.py`` and ``tests/benchmarks/kernel.py`` (both load it
by path: test directories are not packages). Conventions mirrored from skelarm:

* every joint is a revolute joint about z; joint 1 sits at (base_length, 0, 0) in the
  world, joint i+1 at (l_i, 0, 0) in joint i's frame, so joint i's frame is the link-i
  frame (x along the link) rotated by the absolute angle θ_i;
* link i is a point mass m_i at (cx_i, cy_i, 0) with rotational inertia I_i about z
  through the COM (the x/y inertias do not enter planar motion; they are set equal to
  I_i so the 3-D inertia is physically valid);
* gravity is the spatial motion (gx, gy, 0 | 0, 0, 0);
* the tip is an operational frame ``tip`` at (l_n, 0, 0) in the last joint's frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from skelarm.model import ArmModel

FloatArray = NDArray[np.float64]

TIP_FRAME = "tip"


def planar_chain(model: ArmModel, gravity: ArrayLike = (0.0, 0.0)) -> pin.Model:
    """A Pinocchio model of ``model``'s chain, with in-plane ``gravity`` (m/s²)."""
    chain = pin.Model()
    chain.name = "planar_chain"
    parent = 0
    offset = np.array([model.base_length, 0.0, 0.0])
    for i in range(model.num_joints):
        placement = pin.SE3(np.eye(3), offset)
        parent = chain.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
        com = np.array([model.com[i, 0], model.com[i, 1], 0.0])
        rotational = np.eye(3) * model.inertias[i]
        chain.appendBodyToJoint(
            parent, pin.Inertia(float(model.masses[i]), com, rotational), pin.SE3.Identity()
        )
        offset = np.array([model.lengths[i], 0.0, 0.0])
    chain.addFrame(
        pin.Frame(TIP_FRAME, parent, 0, pin.SE3(np.eye(3), offset), pin.FrameType.OP_FRAME)
    )
    set_gravity(chain, gravity)
    return chain


def set_gravity(chain: pin.Model, gravity: ArrayLike) -> None:
    """Set the chain's gravity to the in-plane acceleration ``gravity`` (m/s²)."""
    g = np.asarray(gravity, dtype=float)
    chain.gravity = pin.Motion(np.array([g[0], g[1], 0.0]), np.zeros(3))


def tip_force(
    chain: pin.Model, data: pin.Data, q: ArrayLike, f_tip: ArrayLike
) -> Sequence[pin.Force]:
    """``fext`` for rnea/aba: the world-frame planar force ``f_tip`` (N) acting at the tip.

    Pinocchio wants one spatial force per joint, expressed in that joint's local frame
    about its origin; only the last joint carries one. Runs forward kinematics on
    ``data`` to get the last joint's orientation.
    """
    q = np.asarray(q, dtype=float)
    pin.forwardKinematics(chain, data, q)
    last = chain.njoints - 1
    rotation = data.oMi[last].rotation
    f_world = np.array([*np.asarray(f_tip, dtype=float)[:2], 0.0])
    f_local = rotation.T @ f_world
    lever = chain.frames[chain.getFrameId(TIP_FRAME)].placement.translation
    fext = [pin.Force.Zero() for _ in range(chain.njoints)]
    fext[last] = pin.Force(f_local, np.cross(lever, f_local))
    return pin.StdVec_Force(fext)


def tip_frame_jacobian(chain: pin.Model, data: pin.Data, q: ArrayLike) -> FloatArray:
    """The linear x/y rows of the tip frame's Jacobian in world-aligned axes, shape (2, n)."""
    tip_id = chain.getFrameId(TIP_FRAME)
    J = pin.computeFrameJacobian(
        chain, data, np.asarray(q, dtype=float), tip_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    )
    # A one-column Jacobian comes back from the bindings as a flat (6,) array.
    return np.asarray(J).reshape(6, chain.nv)[:2]


def full_mass_matrix(chain: pin.Model, data: pin.Data, q: ArrayLike) -> FloatArray:
    """pinocchio.crba symmetrised (crba fills only the upper triangle)."""
    upper = np.triu(pin.crba(chain, data, np.asarray(q, dtype=float)))
    return upper + np.triu(upper, 1).T
