"""skelarm-study: parameter studies of skelarm scenarios.

A study file names a base scenario and the values to vary (config key paths such as
``controller.kp``) as a grid, zipped lists or seeded random samples; every run is a
scenario run exactly as ``run_scenario`` runs it, with the joint trackers batched into
one compiled loop over all arms. Results are one row per run (a pandas DataFrame,
Parquet or CSV), on this machine or a Dask cluster::

    import skelarm_study

    table = skelarm_study.run_study("examples/studies/reach_gains.toml", output="results.parquet")
    skelarm_study.plot_study(table, "reach.final_tip_error", "error.png")

The command line is ``skelarm study`` (docs/studies.md).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from skelarm.lazyexports import lazy_exports

if TYPE_CHECKING:
    from skelarm_study.execute import run_study
    from skelarm_study.keypaths import KeyPathError, parse_key_path
    from skelarm_study.store import read_table, write_table
    from skelarm_study.studyfile import Study, load_study, study_from_config

# Imported on first use: the kernel imports this package to load the plugin module
# (`skelarm_study.plugin`) whatever the command, and pandas and Dask are heavy.
_LAZY = {
    "run_study": "skelarm_study.execute",
    "KeyPathError": "skelarm_study.keypaths",
    "parse_key_path": "skelarm_study.keypaths",
    "read_table": "skelarm_study.store",
    "write_table": "skelarm_study.store",
    "Study": "skelarm_study.studyfile",
    "load_study": "skelarm_study.studyfile",
    "study_from_config": "skelarm_study.studyfile",
}

__all__ = [
    "KeyPathError",
    "Study",
    "load_study",
    "parse_key_path",
    "plot_study",
    "read_table",
    "run_study",
    "study_from_config",
    "write_table",
]


def plot_study(*args: Any, **kwargs: Any) -> Any:
    """`skelarm_study.plot.plot_study` (imports matplotlib only when called)."""
    from skelarm_study.plot import plot_study as plot

    return plot(*args, **kwargs)


__getattr__, __dir__ = lazy_exports(globals(), _LAZY)
