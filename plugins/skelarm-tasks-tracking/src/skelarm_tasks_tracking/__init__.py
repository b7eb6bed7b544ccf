"""skelarm_tasks_tracking: the task types ``periodic_curve``, ``trajectory_tracking`` and
``joint_trajectory_tracking`` for skelarm, with their curves (`curves`), zero-phase
filters (`filters`) and interpolators (`interpolate`).

The plugin module registered under the ``skelarm`` entry-point group is
`skelarm_tasks_tracking.plugin`; see the distribution's README for every task key.
"""
