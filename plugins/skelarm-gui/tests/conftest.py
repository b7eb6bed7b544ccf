"""Fixtures for the GUI tests: Qt offscreen, and an in-process test plugin with a
reaching task, a multi-target task, an endpoint spring controller and a joint PD, so
the windows are tested against exactly these types (no installed entry points)."""

from __future__ import annotations

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")  # before anything imports Qt

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
import tomli_w

import skelarm
from skelarm import (
    Controller,
    ControllerSpec,
    Overlay,
    PathMarker,
    Registry,
    SampledJointReference,
    Skeleton,
    TargetMarker,
    Task,
    TaskTypeSpec,
    active_target_index,
    inverse_kinematics,
    multi_target_specs,
)
from skelarm.recording import ChannelInfo


class SpringReach(Controller):
    """Endpoint spring-damper τ = Jᵀ(k (target − p) − d ṗ): retargetable."""

    channels: ClassVar[dict[str, ChannelInfo]] = {
        "equilibrium": ChannelInfo(unit="m", label="equilibrium", columns=("x", "y"))
    }

    def __init__(self, target: np.ndarray, k: float, d: float) -> None:
        self.target = np.array(target, dtype=float)
        self.k, self.d = k, d

    def set_target(self, target: Any) -> None:
        self.target = np.array(target, dtype=float).reshape(2)

    def control(self, t: float, skeleton: Skeleton) -> np.ndarray:
        force = self.k * (self.target - skeleton.tip) - self.d * skeleton.tip_velocity
        return skeleton.jacobian().T @ force

    def log_channels(self) -> dict[str, Any]:
        return {"equilibrium": self.target}


class HoldPD(Controller):
    """Joint PD on the task's joint reference; logs q_ref and error like a tracker."""

    def __init__(self, reference: SampledJointReference, n: int) -> None:
        self.reference = reference
        self._q_ref = np.zeros(n)
        self._error = np.zeros(n)

    def channel_info(self) -> dict[str, ChannelInfo]:
        return {
            "q_ref": ChannelInfo(unit="rad", label="reference"),
            "error": ChannelInfo(unit="rad"),
        }

    def control(self, t: float, skeleton: Skeleton) -> np.ndarray:
        q_r, dq_r, _ = self.reference.sample(t)
        self._q_ref = np.array(q_r)
        self._error = q_r - skeleton.q
        # Gains the 2 ms semi-implicit step keeps stable on these light links (kd·dt/I < 1).
        return 100.0 * self._error + 5.0 * (dq_r - skeleton.dq)

    def log_channels(self) -> dict[str, Any]:
        return {"q_ref": self._q_ref, "error": self._error}


def _reach_reference(task: Task, skeleton: Skeleton, dt: float) -> SampledJointReference:
    goal = inverse_kinematics(skeleton, task.require_target(), q0=skeleton.q).q
    times = np.arange(round(task.duration / dt) + 1) * dt
    s = np.clip(times / task.duration, 0.0, 1.0)[:, None]
    q = skeleton.q + s * (goal - skeleton.q)
    rate = np.gradient(q, dt, axis=0)
    return SampledJointReference(times, q, rate, np.zeros_like(q))


def _reach_overlay(task: Task, skeleton: Skeleton) -> Overlay:
    t = task.require_target()
    return Overlay(
        targets=[TargetMarker(t, task.tolerance, task.color, task.label)],
        paths=[PathMarker(np.array([skeleton.tip, t]), color="gray", style="dashed")],
    )


def _multi_validate(task: Task) -> Task:
    targets = multi_target_specs(task)
    return task.with_target(targets[active_target_index(task)])


def _multi_overlay(task: Task, skeleton: Skeleton) -> Overlay:
    active = active_target_index(task)
    return Overlay(
        targets=[
            TargetMarker(t.pos, t.tolerance, t.color, t.label, active=i == active)
            for i, t in enumerate(multi_target_specs(task))
        ]
    )


def _spring_builder(params: dict[str, Any], skeleton: Skeleton, task: Task) -> Controller:
    return SpringReach(
        task.require_target(), float(params.get("k", 150.0)), float(params.get("d", 25.0))
    )


def _pd_builder(params: dict[str, Any], skeleton: Skeleton, task: Task) -> Controller:
    return HoldPD(task.joint_reference(skeleton, params["dt"]), skeleton.num_joints)


class GuiTestPlugin:
    """Task types ``gui_reach`` / ``gui_multi``; controllers ``gui_spring`` / ``gui_pd``."""

    @skelarm.hookimpl
    def skelarm_task_types(self) -> list[TaskTypeSpec]:
        return [
            TaskTypeSpec(
                "gui_reach",
                reference_builder=_reach_reference,
                overlay=_reach_overlay,
                requires_target=True,
            ),
            TaskTypeSpec(
                "gui_multi",
                validate=_multi_validate,
                reference_builder=_reach_reference,
                overlay=_multi_overlay,
            ),
        ]

    @skelarm.hookimpl
    def skelarm_controllers(self) -> list[ControllerSpec]:
        return [
            ControllerSpec("gui_spring", _spring_builder),
            ControllerSpec("gui_pd", _pd_builder),
        ]


ARM = {
    "skeleton": {
        "link": [
            {"length": 0.5, "mass": 1.0, "inertia": 0.02, "com": [0.25, 0.0]},
            {"length": 0.4, "mass": 0.8, "inertia": 0.01, "com": [0.2, 0.0]},
        ]
    },
    "initial": {"q": [30.0, 60.0]},
}


@pytest.fixture
def registry() -> Registry:
    """A registry with exactly the test plugin, made the default for the test."""
    reg = Registry.from_plugins(GuiTestPlugin(), strict=True)
    with skelarm.use_registry(reg):
        yield reg


def write_scenario(path: Path, task: dict[str, Any], controller: dict[str, Any]) -> Path:
    """A scenario file of the test arm with ``task`` and ``controller`` tables."""
    config = {**ARM, "task": task, "simulator": {"dt": 0.002}, "controller": controller}
    path.write_text(tomli_w.dumps(config), encoding="utf-8")
    return path


@pytest.fixture
def reach_file(tmp_path: Path) -> Path:
    """A reaching scenario with the endpoint spring controller."""
    return write_scenario(
        tmp_path / "reach.toml",
        {"type": "gui_reach", "target": {"pos": [0.3, 0.6], "tolerance": 0.02, "label": "goal"}},
        {"type": "gui_spring", "k": 150.0, "d": 25.0},
    )


MULTI_TASK = {
    "type": "gui_multi",
    "targets": [
        {"pos": [0.5, 0.4], "tolerance": 0.02, "label": "A"},
        {"pos": [-0.2, 0.6], "tolerance": 0.02, "label": "B", "color": "green"},
        [0.3, -0.5],
    ],
    "active": 0,
}


@pytest.fixture
def multi_spring_file(tmp_path: Path) -> Path:
    """A multi-target scenario with the (retargetable) endpoint spring controller."""
    return write_scenario(tmp_path / "multi_spring.toml", MULTI_TASK, {"type": "gui_spring"})


@pytest.fixture
def multi_pd_file(tmp_path: Path) -> Path:
    """A multi-target scenario with a joint tracker (rebuilt on retarget)."""
    return write_scenario(tmp_path / "multi_pd.toml", MULTI_TASK, {"type": "gui_pd"})


@pytest.fixture
def robot_file(tmp_path: Path) -> Path:
    """A robot-only file (skeleton + initial) with gravity, for the inspector and sandbox."""
    path = tmp_path / "robot.toml"
    path.write_text(
        tomli_w.dumps({**ARM, "simulator": {"gravity": [0.0, -9.81], "friction": 0.05}}),
        encoding="utf-8",
    )
    return path


IMAGES = Path(__file__).resolve().parents[3] / "docs" / "images"


@pytest.fixture
def registry_with():
    """``registry_with(*specs)``: the test plugin plus extra `ControllerSpec`s, made the
    default registry for the rest of the test."""
    import contextlib

    with contextlib.ExitStack() as stack:

        def _make(*specs: ControllerSpec) -> Registry:
            class Extra:
                @skelarm.hookimpl
                def skelarm_controllers(self) -> list[ControllerSpec]:
                    return list(specs)

            reg = Registry.from_plugins(GuiTestPlugin(), Extra(), strict=True)
            stack.enter_context(skelarm.use_registry(reg))
            return reg

        yield _make


@pytest.fixture
def scenario_file(tmp_path: Path):
    """``scenario_file(name, task, controller)``: `write_scenario` into the test's tmp dir."""
    return lambda name, task, controller: write_scenario(tmp_path / name, task, controller)


@pytest.fixture(autouse=True)
def _no_modal_questions(monkeypatch):
    """Windows closed at teardown must not block on "unsaved recording" questions; the
    tests of those questions patch the answer they need."""
    from skelarm_gui.recorder import TeachRecorderWindow
    from skelarm_gui.simulator import SimulatorWindow

    monkeypatch.setattr(SimulatorWindow, "confirm_close", lambda self: "discard")
    monkeypatch.setattr(TeachRecorderWindow, "confirm_discard", lambda self: True)
