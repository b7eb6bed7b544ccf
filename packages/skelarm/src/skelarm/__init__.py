"""skelarm: simulate and control planar robot arms.

The kernel: the robot model (`ArmModel`, `Skeleton`), kinematics and dynamics as pure
functions of (model, state), the fixed-step loop (`simulate_controlled`), the run log
(`StateLog`), scenarios (`load_scenario`, `run_scenario`, `rerun_log`) and the plugin
registries through which every task type and controller arrives.

    >>> from skelarm import load_scenario, run_scenario
    >>> log = run_scenario(load_scenario("examples/reach.toml"))  # doctest: +SKIP
    >>> log["tip"][-1]  # doctest: +SKIP

``import skelarm`` never imports Qt (the GUI is the ``skelarm-gui`` plugin) and imports
nothing heavy: each name below is imported from its module on first access, and the
compiled kernels import numba only when one is first called (`skelarm.lazyjit`).
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING

from skelarm.lazyexports import lazy_exports

if TYPE_CHECKING:
    from skelarm import kernels
    from skelarm.config import (
        ConfigError,
    )
    from skelarm.control import (
        Controller,
        JointReference,
        Retargetable,
        SampledJointReference,
        SampledTaskReference,
    )
    from skelarm.dynamics import (
        bias_forces,
        forward_dynamics,
        gravity_torques,
        kinetic_energy,
        mass_matrix,
        potential_energy,
        rnea,
    )
    from skelarm.hookspecs import (
        hookimpl,
    )
    from skelarm.kinematics import (
        IKResult,
        Kinematics,
        forward_kinematics,
        inverse_kinematics,
        jacobian,
        jdot_qdot,
        tip_position,
        two_link_ik,
    )
    from skelarm.model import (
        ArmModel,
        JointLimitWarning,
        Skeleton,
    )
    from skelarm.plugins import (
        Registry,
        build_controller,
        controller_types,
        get_registry,
        reference_builders,
        register_controller,
        register_reference_builder,
        register_task_type,
        task_types,
        use_registry,
    )
    from skelarm.recording import (
        ChannelInfo,
        LogFormatError,
        StateLog,
    )
    from skelarm.scenario import (
        Scenario,
        compare_logs,
        export_scenario_toml,
        load_reference_log,
        load_scenario,
        rerun_log,
        run_metrics,
        run_scenario,
        scenario_from_config,
        scenario_from_log,
    )
    from skelarm.simulate import (
        ControllerError,
        RunInterrupted,
        Simulation,
        SimulationError,
        simulate_controlled,
    )
    from skelarm.specs import (
        BatchedMetricSpec,
        CommandSpec,
        ControllerSpec,
        CurveSpec,
        MetricSpec,
        Overlay,
        PathMarker,
        ReferenceBuilderSpec,
        RunBatch,
        TargetMarker,
        TaskTypeSpec,
    )
    from skelarm.task import (
        Simulator,
        Target,
        Task,
        active_target_index,
        apply_active_target,
        multi_target_specs,
    )

# Public name → the module it lives in, imported on first access (PEP 562).
_LAZY: dict[str, tuple[str, ...]] = {
    "skelarm.config": ("ConfigError",),
    "skelarm.control": (
        "Controller",
        "JointReference",
        "Retargetable",
        "SampledJointReference",
        "SampledTaskReference",
    ),
    "skelarm.dynamics": (
        "bias_forces",
        "forward_dynamics",
        "gravity_torques",
        "kinetic_energy",
        "mass_matrix",
        "potential_energy",
        "rnea",
    ),
    "skelarm.hookspecs": ("hookimpl",),
    "skelarm.kinematics": (
        "IKResult",
        "Kinematics",
        "forward_kinematics",
        "inverse_kinematics",
        "jacobian",
        "jdot_qdot",
        "tip_position",
        "two_link_ik",
    ),
    "skelarm.model": (
        "ArmModel",
        "JointLimitWarning",
        "Skeleton",
    ),
    "skelarm.plugins": (
        "Registry",
        "build_controller",
        "controller_types",
        "get_registry",
        "reference_builders",
        "register_controller",
        "register_reference_builder",
        "register_task_type",
        "task_types",
        "use_registry",
    ),
    "skelarm.recording": (
        "ChannelInfo",
        "LogFormatError",
        "StateLog",
    ),
    "skelarm.scenario": (
        "Scenario",
        "compare_logs",
        "export_scenario_toml",
        "load_reference_log",
        "load_scenario",
        "rerun_log",
        "run_metrics",
        "run_scenario",
        "scenario_from_config",
        "scenario_from_log",
    ),
    "skelarm.simulate": (
        "ControllerError",
        "RunInterrupted",
        "Simulation",
        "SimulationError",
        "simulate_controlled",
    ),
    "skelarm.specs": (
        "BatchedMetricSpec",
        "CommandSpec",
        "ControllerSpec",
        "CurveSpec",
        "MetricSpec",
        "Overlay",
        "PathMarker",
        "ReferenceBuilderSpec",
        "RunBatch",
        "TargetMarker",
        "TaskTypeSpec",
    ),
    "skelarm.task": (
        "Simulator",
        "Target",
        "Task",
        "active_target_index",
        "apply_active_target",
        "multi_target_specs",
    ),
}
_MODULE_OF = {name: module for module, names in _LAZY.items() for name in names}
_MODULE_OF["kernels"] = "skelarm.kernels"
__getattr__, __dir__ = lazy_exports(globals(), _MODULE_OF, submodules=["kernels"])

try:
    __version__ = version("skelarm")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0.0.0"


__all__ = [
    "ArmModel",
    "BatchedMetricSpec",
    "ChannelInfo",
    "CommandSpec",
    "ConfigError",
    "Controller",
    "ControllerError",
    "ControllerSpec",
    "CurveSpec",
    "IKResult",
    "JointLimitWarning",
    "JointReference",
    "Kinematics",
    "LogFormatError",
    "MetricSpec",
    "Overlay",
    "PathMarker",
    "ReferenceBuilderSpec",
    "Registry",
    "Retargetable",
    "RunBatch",
    "RunInterrupted",
    "SampledJointReference",
    "SampledTaskReference",
    "Scenario",
    "Simulation",
    "SimulationError",
    "Simulator",
    "Skeleton",
    "StateLog",
    "Target",
    "TargetMarker",
    "Task",
    "TaskTypeSpec",
    "__version__",
    "active_target_index",
    "apply_active_target",
    "bias_forces",
    "build_controller",
    "compare_logs",
    "controller_types",
    "export_scenario_toml",
    "forward_dynamics",
    "forward_kinematics",
    "get_registry",
    "gravity_torques",
    "hookimpl",
    "inverse_kinematics",
    "jacobian",
    "jdot_qdot",
    "kernels",
    "kinetic_energy",
    "load_reference_log",
    "load_scenario",
    "mass_matrix",
    "multi_target_specs",
    "potential_energy",
    "reference_builders",
    "register_controller",
    "register_reference_builder",
    "register_task_type",
    "rerun_log",
    "rnea",
    "run_metrics",
    "run_scenario",
    "scenario_from_config",
    "scenario_from_log",
    "simulate_controlled",
    "study",
    "task_types",
    "tip_position",
    "two_link_ik",
    "use_registry",
]


def study(study_file: object, **options: object) -> object:
    """Run a study file and return its results table (a pandas DataFrame).

    Studies are the skelarm-study distribution (``pip install skelarm-study``); this is
    ``skelarm_study.run_study(study_file, **options)`` (its keywords: ``output``,
    ``resume``, ``workers``, ``scheduler``, ``save_logs``, …), imported only when called,
    so ``import skelarm`` loads neither the plugin nor pandas nor Dask.
    """
    try:
        from skelarm_study import run_study
    except ImportError as exc:
        raise ImportError(
            "skelarm.study needs the skelarm-study distribution: pip install skelarm-study"
        ) from exc
    return run_study(study_file, **options)  # type: ignore[arg-type]
