"""The robot model (frozen geometry and inertia) and the `Skeleton` that poses it.

A planar serial arm: a fixed base link of length ``base_length`` along +x, so joint 1
sits at ``(base_length, 0)``; then one revolute joint per link. Link *i* has its own
frame rotated by the absolute angle θ_i = q_1 + … + q_i, with x along the link.

Everything here is SI units and radians; degrees exist only in config files.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ArmModel", "JointLimitWarning", "Skeleton"]

FloatArray = NDArray[np.float64]

# Column layout of `ArmModel.packed`, the single array the compiled kernels read.
LENGTH, MASS, INERTIA, COM_X, COM_Y, Q_MIN, Q_MAX = range(7)


def _degrees(angle: float) -> str:
    """``angle`` (rad) in degrees for a message: ``200.0``, but ``1e+308`` not 309 digits."""
    degrees = float(np.rad2deg(angle))
    return f"{degrees:.1f}" if abs(degrees) < 1e6 else f"{degrees:.6g}"


class JointLimitWarning(UserWarning):
    """A requested pose was outside the joint limits and has been clamped."""


def _frozen_array(value: ArrayLike, shape: tuple[int, ...] | None = None) -> FloatArray:
    array = np.array(value, dtype=np.float64)
    if shape is not None:
        array = array.reshape(shape)
    array.flags.writeable = False
    return array


@attrs.frozen(eq=False)
class ArmModel:
    """Geometry and inertia of a planar serial arm (immutable).

    Attributes:
        base_length: length of the fixed base link along +x (m).
        lengths: link lengths, shape (n,) (m).
        masses: link masses, shape (n,) (kg).
        inertias: link rotational inertias about their COM, shape (n,) (kg·m²).
        com: COM offsets from each link's joint in the link frame, shape (n, 2) (m).
        limits: joint limits ``[min, max]`` per joint, shape (n, 2) (rad).
    """

    base_length: float = attrs.field(converter=float)
    lengths: FloatArray = attrs.field(converter=_frozen_array)
    masses: FloatArray = attrs.field(converter=_frozen_array)
    inertias: FloatArray = attrs.field(converter=_frozen_array)
    com: FloatArray = attrs.field(converter=lambda v: _frozen_array(v, (-1, 2)))
    limits: FloatArray = attrs.field(converter=lambda v: _frozen_array(v, (-1, 2)))
    packed: FloatArray = attrs.field(init=False, repr=False)
    state_shape: tuple[int] = attrs.field(init=False, repr=False)

    def __attrs_post_init__(self) -> None:
        n = self.lengths.shape[0]
        for name in ("masses", "inertias", "com", "limits"):
            if getattr(self, name).shape[0] != n:
                raise ValueError(
                    f"ArmModel.{name} has {getattr(self, name).shape[0]} rows for {n} links"
                )
        if n == 0:
            raise ValueError("ArmModel needs at least one link")
        packed = np.column_stack([self.lengths, self.masses, self.inertias, self.com, self.limits])
        packed.flags.writeable = False
        object.__setattr__(self, "packed", np.ascontiguousarray(packed))
        object.__setattr__(self, "state_shape", (n,))

    @classmethod
    def from_links(
        cls,
        lengths: Sequence[float],
        masses: Sequence[float],
        inertias: Sequence[float],
        com: ArrayLike | None = None,
        limits: ArrayLike | None = None,
        base_length: float = 0.0,
    ) -> ArmModel:
        """Build a model from per-link sequences; COM defaults to the joint, limits to ±π."""
        n = len(lengths)
        com_array = np.zeros((n, 2)) if com is None else np.asarray(com, dtype=float)
        limits_array = (
            np.tile([-np.pi, np.pi], (n, 1)) if limits is None else np.asarray(limits, dtype=float)
        )
        return cls(base_length, lengths, masses, inertias, com_array, limits_array)

    @property
    def num_joints(self) -> int:
        """Number of actuated joints (= number of links)."""
        return int(self.lengths.shape[0])

    @property
    def reach(self) -> float:
        """Largest distance from joint 1 that the tip can reach (m)."""
        return float(self.lengths.sum())

    def clip(self, q: ArrayLike) -> FloatArray:
        """Clip joint angles (..., n) into the joint limits."""
        return np.clip(np.asarray(q, dtype=float), self.limits[:, 0], self.limits[:, 1])

    def to_dict(self) -> dict[str, Any]:
        """A plain, TOML-serialisable description (SI units, radians)."""
        return {
            "base_length": self.base_length,
            "links": [
                {
                    "length": float(self.lengths[i]),
                    "mass": float(self.masses[i]),
                    "inertia": float(self.inertias[i]),
                    "com": [float(c) for c in self.com[i]],
                    "limits": [float(v) for v in self.limits[i]],
                }
                for i in range(self.num_joints)
            ],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ArmModel:
        """Inverse of `to_dict`."""
        links = data["links"]
        return cls(
            base_length=data.get("base_length", 0.0),
            lengths=[link["length"] for link in links],
            masses=[link["mass"] for link in links],
            inertias=[link["inertia"] for link in links],
            com=[link.get("com", [0.0, 0.0]) for link in links],
            limits=[link.get("limits", [-np.pi, np.pi]) for link in links],
        )


class Skeleton:
    """An `ArmModel` posed at a state (q, q̇), with its kinematics cached.

    ``skeleton.q = …`` is the user-facing way to pose the arm: it clamps into the
    joint limits and warns (`JointLimitWarning`) naming each clamped joint.
    `set_state` is the unchecked fast path the simulation loop uses.
    """

    __slots__ = ("_dq", "_kinematics", "_q", "model")

    def __init__(self, model: ArmModel, q: ArrayLike | None = None, dq: ArrayLike | None = None):
        self.model = model
        n = model.num_joints
        self._q = np.zeros(n)
        self._dq = np.zeros(n)
        self._kinematics: Any = None
        if q is not None:
            self.q = q
        if dq is not None:
            self.dq = dq

    # -- state -----------------------------------------------------------------------
    @property
    def num_joints(self) -> int:
        """Number of actuated joints."""
        return self.model.num_joints

    @property
    def q(self) -> FloatArray:
        """Joint angles (rad), a read-only array of shape (n,)."""
        view = self._q.view()
        view.flags.writeable = False
        return view

    @q.setter
    def q(self, value: ArrayLike) -> None:
        self.set_pose(value)

    @property
    def dq(self) -> FloatArray:
        """Joint velocities (rad/s), a read-only array of shape (n,)."""
        view = self._dq.view()
        view.flags.writeable = False
        return view

    @dq.setter
    def dq(self, value: ArrayLike) -> None:
        self._dq = self._checked(value, "dq")
        self._kinematics = None

    def _checked(self, value: ArrayLike, name: str) -> FloatArray:
        array = np.array(value, dtype=np.float64).reshape(-1)
        if array.shape != (self.num_joints,):
            raise ValueError(
                f"{name} needs {self.num_joints} values (one per joint), got {array.shape[0]}"
            )
        if not np.all(np.isfinite(array)):
            raise ValueError(f"{name} must be finite, got {array.tolist()}")
        return array

    def set_pose(self, q: ArrayLike, *, source: str = "pose") -> list[str]:
        """Pose the arm at ``q`` (rad), clamping into the limits.

        Returns the clamp messages (``joint 2: 200.0 deg -> 180.0 deg``) and emits one
        `JointLimitWarning` listing them when any joint was clamped.
        """
        requested = self._checked(q, "q")
        clamped = self.model.clip(requested)
        messages = [
            f"joint {i + 1}: {_degrees(requested[i])} deg -> {_degrees(clamped[i])} deg"
            for i in np.flatnonzero(clamped != requested)
        ]
        if messages:
            warnings.warn(
                f"{source} outside the joint limits, clamped: " + "; ".join(messages),
                JointLimitWarning,
                stacklevel=3,
            )
        self._q = clamped
        self._kinematics = None
        return messages

    def set_state(self, q: FloatArray, dq: FloatArray) -> None:
        """Set the state without checks or clamping (the simulation loop's fast path)."""
        self._q = q
        self._dq = dq
        self._kinematics = None

    def clone(self) -> Skeleton:
        """An independent copy (the model is shared: it is immutable)."""
        other = Skeleton.__new__(Skeleton)
        other.model = self.model
        other._q = self._q.copy()
        other._dq = self._dq.copy()
        other._kinematics = self._kinematics
        return other

    # -- kinematics (cached per state) ---------------------------------------------------
    @property
    def kinematics(self) -> Any:
        """Forward kinematics at the current state (`skelarm.kinematics.Kinematics`)."""
        if self._kinematics is None:
            from skelarm.kinematics import forward_kinematics

            kinematics = forward_kinematics(self.model, self._q, self._dq)
            # The cache is shared by clones and read by controllers: make it read-only,
            # like q and dq, so an in-place edit cannot corrupt another reader.
            for value in attrs.astuple(kinematics, recurse=False):
                if isinstance(value, np.ndarray):
                    value.flags.writeable = False
            self._kinematics = kinematics
        return self._kinematics

    @property
    def tip(self) -> FloatArray:
        """Tip position (m), shape (2,)."""
        return self.kinematics.tip

    @property
    def tip_velocity(self) -> FloatArray:
        """Tip velocity (m/s), shape (2,)."""
        return self.kinematics.tip_velocity

    @property
    def joint_positions(self) -> FloatArray:
        """Positions of joints 1..n (m), shape (n, 2)."""
        return self.kinematics.joints

    @property
    def com_positions(self) -> FloatArray:
        """Positions of the link COMs (m), shape (n, 2)."""
        return self.kinematics.coms

    @property
    def points(self) -> FloatArray:
        """The polyline to draw: origin, joints 1..n, tip; shape (n + 2, 2)."""
        return np.vstack([np.zeros((1, 2)), self.joint_positions, self.tip[None, :]])

    def jacobian(self) -> FloatArray:
        """Endpoint Jacobian at the current pose, shape (2, n)."""
        return self.kinematics.jacobian

    # -- construction ------------------------------------------------------------------
    @classmethod
    def from_config(cls, config: Mapping[str, Any], *, source: str | None = None) -> Skeleton:
        """Build from a parsed config mapping (``[skeleton]`` + optional ``[initial]``)."""
        from skelarm.config import skeleton_from_config

        return skeleton_from_config(config, source=source)

    @classmethod
    def from_toml(cls, path: str | Path) -> Skeleton:
        """Read ``[skeleton]`` and ``[initial]`` (or the legacy flat layout) from a file."""
        from skelarm.config import load_toml, skeleton_from_config

        return skeleton_from_config(load_toml(path), source=str(path))

    def apply_initial_toml(self, path: str | Path) -> None:
        """Pose the arm from the ``[initial]`` table of another file."""
        from skelarm.config import apply_initial_config, load_toml

        apply_initial_config(self, load_toml(path), source=str(path))

    def to_dict(self) -> dict[str, Any]:
        """Geometry and state as plain data (SI units, radians)."""
        return {**self.model.to_dict(), "q": self._q.tolist(), "dq": self._dq.tolist()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Skeleton:
        """Inverse of `to_dict`."""
        skeleton = cls(ArmModel.from_dict(data))
        skeleton.set_state(
            np.array(data.get("q", skeleton._q), dtype=float),
            np.array(data.get("dq", skeleton._dq), dtype=float),
        )
        return skeleton

    def __repr__(self) -> str:
        q_deg = np.round(np.rad2deg(self._q), 2).tolist()
        return f"Skeleton(num_joints={self.num_joints}, q_deg={q_deg})"
