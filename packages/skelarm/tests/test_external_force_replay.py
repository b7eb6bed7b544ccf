"""A tip force applied during a run (a GUI drag) is logged and replayed by rerun_log."""

from typing import ClassVar

import numpy as np

from skelarm import (
    ChannelInfo,
    Controller,
    ControllerSpec,
    Registry,
    SampledJointReference,
    TaskTypeSpec,
    compare_logs,
    rerun_log,
    run_scenario,
    scenario_from_config,
)


class _HoldPD(Controller):
    channels: ClassVar[dict[str, ChannelInfo]] = {"q_ref": ChannelInfo(unit="rad")}

    def __init__(self, params, skeleton, task):
        self.reference = task.joint_reference(skeleton, params["dt"])

    def control(self, t, skeleton):
        q_ref, dq_ref, _ = self.reference.sample(t)
        self._q_ref = q_ref
        return 60.0 * (q_ref - skeleton.q) + 8.0 * (dq_ref - skeleton.dq)

    def log_channels(self):
        return {"q_ref": self._q_ref}


def _hold_reference(task, skeleton, dt):
    times = np.arange(round(task.duration / dt) + 1) * dt
    q = np.tile(skeleton.q, (len(times), 1))
    return SampledJointReference(times, q, np.zeros_like(q), np.zeros_like(q))


REGISTRY = Registry()
REGISTRY.register(TaskTypeSpec("hold", reference_builder=_hold_reference))
REGISTRY.register(ControllerSpec("hold_pd", _HoldPD))
CONFIG = {
    "skeleton": {
        "link": [
            {"length": 1.0, "mass": 1.0, "inertia": 0.1, "com": [0.5, 0.0]},
            {"length": 0.8, "mass": 0.8, "inertia": 0.05, "com": [0.4, 0.0]},
        ]
    },
    "initial": {"q": [30.0, 60.0]},
    "task": {"type": "hold", "duration": 0.4},
    "controller": {"type": "hold_pd"},
}


def test_a_push_moves_the_arm_is_logged_and_replays_bit_for_bit():
    scenario = scenario_from_config(CONFIG, registry=REGISTRY)
    steps = 200
    force = np.zeros((steps + 1, 2))
    force[20:80] = [5.0, -3.0]
    pushed = run_scenario(scenario, external_force=force)
    calm = run_scenario(scenario)
    assert np.array_equal(pushed["f_ext"], force)
    assert "f_ext" not in calm
    assert np.max(np.abs(pushed["q"] - calm["q"])) > 1e-3  # the push did something
    assert compare_logs(pushed, rerun_log(pushed, registry=REGISTRY)) == []
