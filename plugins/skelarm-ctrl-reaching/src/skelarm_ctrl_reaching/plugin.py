"""The ``skelarm`` plugin of skelarm-ctrl-reaching: five reaching controllers and the human-likeness metrics."""

from __future__ import annotations

import skelarm
from skelarm import BatchedMetricSpec, ControllerSpec, MetricSpec
from skelarm_ctrl_reaching.builders import (
    AdaptiveShapingParams,
    OnlineShapingParams,
    PositionDependentShapingParams,
    TimeVaryingStiffnessParams,
    VirtualSpringDamperParams,
    build_adaptive_shaping,
    build_online_shaping,
    build_position_dependent_shaping,
    build_time_varying_stiffness,
    build_virtual_spring_damper,
    defaults_of,
)
from skelarm_ctrl_reaching.metrics import (
    HUMAN_LIKENESS_UNITS,
    human_likeness,
    human_likeness_batch,
)

REACHING_TASK_TYPES = ("reaching", "multi_target_reaching")

CONTROLLER_TYPES = [
    # (type, builder, params class, summary)
    (
        "virtual_spring_damper",
        build_virtual_spring_damper,
        VirtualSpringDamperParams,
        "tip spring-damper to the target (Arimoto & Sekimoto 2006)",
    ),
    (
        "time_varying_stiffness",
        build_time_varying_stiffness,
        TimeVaryingStiffnessParams,
        "tip spring to the target with a smoothly rising stiffness (Sekimoto & Arimoto 2006)",
    ),
    (
        "online_shaping",
        build_online_shaping,
        OnlineShapingParams,
        "spring to a lagged blend of target and tip (Seto & Sugihara 2009)",
    ),
    (
        "position_dependent_shaping",
        build_position_dependent_shaping,
        PositionDependentShapingParams,
        "online shaping with a ratio that grows as the reach progresses (Seto & Sugihara 2010)",
    ),
    (
        "adaptive_shaping",
        build_adaptive_shaping,
        AdaptiveShapingParams,
        "online shaping from an adapting apparent initial point (Seto & Sugihara 2010)",
    ),
]


@skelarm.hookimpl
def skelarm_controllers() -> list[ControllerSpec]:
    """The five endpoint reaching laws of SPEC §7."""
    return [
        ControllerSpec(name=name, builder=builder, summary=summary, defaults=defaults_of(params))
        for name, builder, params, summary in CONTROLLER_TYPES
    ]


@skelarm.hookimpl
def skelarm_metrics() -> list[MetricSpec]:
    """Human-likeness of a reach (straightness, speed peaks, peak timing, initial acceleration)."""
    return [
        MetricSpec(
            name="human_likeness",
            compute=human_likeness,
            task_types=REACHING_TASK_TYPES,
            summary="path straightness, speed peaks, peak-speed timing, peak initial acceleration",
            metrics=HUMAN_LIKENESS_UNITS,
        )
    ]


@skelarm.hookimpl
def skelarm_batched_metrics() -> list[BatchedMetricSpec]:
    """Human-likeness of many reaches at once (used by studies)."""
    return [
        BatchedMetricSpec(
            name="human_likeness",
            compute=human_likeness_batch,
            summary="the human-likeness metrics of many runs at once",
            metrics=HUMAN_LIKENESS_UNITS,
        )
    ]
