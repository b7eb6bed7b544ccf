"""Run edges that single-line mutations of the kernel slipped past (issue 18 item 12):
a non-finite *state* stopping the run, a singular mass matrix, the final row of the
external-force input, the newest readable log schema."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from skelarm import Controller, SimulationError, Skeleton, StateLog, simulate_controlled
from skelarm.dynamics import forward_dynamics, mass_matrix
from skelarm.model import ArmModel
from skelarm.recording import METADATA_KEY, SCHEMA_VERSION, LogFormatError


def two_link(
    masses: tuple[float, float] = (1.0, 0.8), inertias: tuple[float, float] = (0.1, 0.05)
) -> ArmModel:
    return ArmModel(
        base_length=0.0,
        lengths=[1.0, 0.8],
        masses=list(masses),
        inertias=list(inertias),
        com=[(0.5, 0.0), (0.4, 0.0)],
        limits=[(-3.0, 3.0), (-3.0, 3.0)],
    )


class Constant(Controller):
    def __init__(self, tau: float) -> None:
        self.tau = tau

    def control(self, t: float, skeleton: Skeleton) -> np.ndarray:
        return np.full(skeleton.num_joints, self.tau)


def test_a_finite_torque_that_makes_the_state_non_finite_stops_the_run() -> None:
    # 1e308 N·m is finite, so the torque check passes; the integrated velocity overflows
    # (without hard stops, which would clamp it).
    with pytest.raises(SimulationError) as caught:
        simulate_controlled(
            Skeleton(two_link()), Constant(1e308), duration=0.1, dt=0.002, enforce_limits=False
        )
    error = caught.value
    assert error.quantity == "state"
    assert error.step == 0 and error.time == 0.0
    assert "the state became non-finite after integrating" in str(error)
    assert len(error.log) == 1  # the frame recorded before the integration that failed


def test_a_singular_mass_matrix_stops_the_run_instead_of_running_on() -> None:
    model = two_link(masses=(1.0, 0.0), inertias=(0.1, 0.0))  # the last link moves nothing
    assert np.linalg.matrix_rank(mass_matrix(model, np.zeros(2))) == 1
    assert not np.all(np.isfinite(forward_dynamics(model, np.zeros(2), np.zeros(2), np.ones(2))))
    with pytest.raises(SimulationError) as caught:
        simulate_controlled(Skeleton(model), Constant(1.0), duration=0.01, dt=0.002)
    assert caught.value.quantity == "state"


def test_the_last_row_of_the_external_force_input_is_applied_to_the_final_frame() -> None:
    steps = 5
    forces = np.zeros((steps + 1, 2))
    forces[:steps] = [1.0, -2.0]
    forces[steps] = [7.0, 3.0]  # only the final frame sees this row
    log = simulate_controlled(
        Skeleton(two_link()), Constant(0.0), duration=0.01, dt=0.002, external_force=forces
    )
    assert len(log) == steps + 1
    np.testing.assert_array_equal(log["f_ext"][:steps], forces[:steps])
    np.testing.assert_array_equal(log["f_ext"][-1], [7.0, 3.0])
    without = simulate_controlled(
        Skeleton(two_link()), Constant(0.0), duration=0.01, dt=0.002, external_force=forces[:steps]
    )
    np.testing.assert_array_equal(without["f_ext"][-1], [0.0, 0.0])


def _log_of_schema(path: Path, version: int) -> Path:
    meta = {
        "schema_version": version,
        "producer": "test",
        "created_at": "2024-01-01T00:00:00+00:00",
        "frames": 2,
        "channel": [{"name": "time", "shape": []}],
    }
    with zipfile.ZipFile(path, "w") as archive:
        for name, array in (
            ("time", np.array([0.0, 0.1])),
            (METADATA_KEY, np.frombuffer(tomli_w.dumps(meta).encode(), dtype=np.uint8)),
        ):
            buffer = io.BytesIO()
            np.save(buffer, array)
            archive.writestr(f"{name}.npy", buffer.getvalue())
    return path


def test_the_newest_schema_is_read_and_the_next_one_is_refused(tmp_path: Path) -> None:
    newest = StateLog.load(_log_of_schema(tmp_path / "newest.sklog.npz", SCHEMA_VERSION))
    assert newest.schema_version == SCHEMA_VERSION and len(newest) == 2
    path = _log_of_schema(tmp_path / "next.sklog.npz", SCHEMA_VERSION + 1)
    with pytest.raises(
        LogFormatError,
        match=f"schema {SCHEMA_VERSION + 1}; this version reads up to {SCHEMA_VERSION}",
    ):
        StateLog.load(path)


@pytest.mark.parametrize(("duration", "dt"), [(0.3, 0.1), (0.7, 0.1), (0.006, 0.002)])
def test_a_duration_that_is_a_multiple_of_dt_in_decimal_runs_to_its_end(
    duration: float, dt: float
) -> None:
    # 0.3 / 0.1 is 2.9999999999999996 in binary floating point: truncating the step
    # count would silently drop the last step; the run must end at its duration.
    log = simulate_controlled(Skeleton(two_link()), Constant(0.0), duration=duration, dt=dt)
    assert log["time"][-1] == pytest.approx(duration, abs=1e-12)
    assert len(log) == round(duration / dt) + 1
