"""Human-likeness metrics on synthetic tip trajectories with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

import skelarm_ctrl_reaching.plugin as reaching_plugin
from skelarm import Registry, StateLog, Task
from skelarm_ctrl_reaching.metrics import (
    count_speed_peaks,
    human_likeness,
    max_path_deviation,
    movement_interval,
    path_straightness,
    peak_initial_acceleration,
    peak_speed_time_ratio,
    tip_speed,
)

T = 1.0
TIME = np.linspace(0.0, 1.5, 1501)  # 1 ms grid, the reach lasts T = 1 s, then rest
START, END = np.array([0.0, 0.0]), np.array([0.3, 0.4])  # 0.5 m reach


def minimum_jerk(time: np.ndarray, t0: float, duration: float) -> np.ndarray:
    """s(u) = 10u³ − 15u⁴ + 6u⁵ with u = (t − t0)/duration clipped to [0, 1]."""
    u = np.clip((time - t0) / duration, 0.0, 1.0)
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def straight_reach(time: np.ndarray = TIME) -> np.ndarray:
    return START + minimum_jerk(time, 0.0, T)[:, None] * (END - START)


def test_a_minimum_jerk_reach_has_one_speed_peak_at_half_the_movement_time():
    tip = straight_reach()
    speed = tip_speed(TIME, tip)
    assert count_speed_peaks(speed) == 1
    assert peak_speed_time_ratio(TIME, speed) == pytest.approx(0.5, abs=2e-3)
    # peak speed of minimum jerk: 15/8 · L / T
    assert np.max(speed) == pytest.approx(1.875 * 0.5, rel=1e-4)


def test_a_double_bump_has_two_speed_peaks():
    # Two 0.25 m submovements, 0.5 s each, separated by a 0.2 s pause.
    s = 0.5 * minimum_jerk(TIME, 0.0, 0.5) + 0.5 * minimum_jerk(TIME, 0.7, 0.5)
    tip = START + s[:, None] * (END - START)
    assert count_speed_peaks(tip_speed(TIME, tip)) == 2


def test_overlapping_submovements_with_a_clear_dip_count_as_two():
    # The second starts before the first ends: the speed dips to about half, not zero.
    s = 0.5 * minimum_jerk(TIME, 0.0, 0.6) + 0.5 * minimum_jerk(TIME, 0.45, 0.6)
    speed = tip_speed(TIME, START + s[:, None] * (END - START))
    assert count_speed_peaks(speed) == 2


def test_small_ripples_on_a_bell_are_not_peaks():
    bell = tip_speed(TIME, straight_reach())
    ripple = 0.03 * np.max(bell) * np.sin(2 * math.pi * 25 * TIME) * (bell > 0.2 * np.max(bell))
    assert count_speed_peaks(bell + ripple) == 1


def test_a_profile_that_ends_while_rising_counts_its_last_peak():
    assert count_speed_peaks(np.linspace(0.0, 1.0, 50)) == 1
    assert count_speed_peaks(np.zeros(50)) == 0


def test_a_straight_path_has_straightness_one_and_no_deviation():
    tip = straight_reach()
    assert path_straightness(tip) == pytest.approx(1.0, abs=1e-12)
    assert max_path_deviation(tip, END) == pytest.approx(0.0, abs=1e-12)


def test_a_semicircle_has_straightness_two_over_pi_and_deviates_by_its_radius():
    angle = np.linspace(math.pi, 0.0, 2001)
    tip = np.stack([np.cos(angle), np.sin(angle)], axis=1)  # from (−1, 0) to (1, 0), radius 1
    assert path_straightness(tip) == pytest.approx(2.0 / math.pi, rel=1e-6)
    assert max_path_deviation(tip, [1.0, 0.0]) == pytest.approx(1.0)


def test_a_tip_at_rest_has_no_peaks_and_undefined_ratios():
    tip = np.zeros((100, 2))
    time = np.linspace(0.0, 1.0, 100)
    speed = tip_speed(time, tip)
    assert count_speed_peaks(speed) == 0
    assert path_straightness(tip) is None
    assert movement_interval(time, speed) is None
    assert peak_speed_time_ratio(time, speed) is None


def test_peak_initial_acceleration_of_a_constant_acceleration_start():
    # p = ½ a t² along x for the first 0.2 s: the acceleration is a = 3 m/s² throughout.
    time = np.linspace(0.0, 0.2, 201)
    tip = np.stack([0.5 * 3.0 * time**2, np.zeros_like(time)], axis=1)
    assert peak_initial_acceleration(time, tip) == pytest.approx(3.0, rel=1e-6)


def test_peak_initial_acceleration_of_a_minimum_jerk_start_is_its_early_maximum():
    # p̈ = L/T² (60u − 180u² + 120u³) rises over the first 0.1 s; at u = 0.1: 6 − 1.8 + 0.12
    tip = straight_reach()
    expected = 0.5 * (60 * 0.1 - 180 * 0.01 + 120 * 0.001)
    assert peak_initial_acceleration(TIME, tip) == pytest.approx(expected, rel=1e-3)


def test_mismatched_time_and_tip_are_rejected():
    with pytest.raises(ValueError, match="tip must have shape"):
        tip_speed(np.arange(3.0), np.zeros((4, 2)))


def test_human_likeness_reads_the_log_and_the_task_target():
    log = StateLog.from_channels({"time": TIME, "tip": straight_reach()})
    task = Task(type="reaching", target=END, duration=1.5)
    metrics = human_likeness(log, task)
    assert metrics["speed_peaks"] == 1
    assert metrics["path_straightness"] == pytest.approx(1.0)
    assert metrics["max_path_deviation"] == pytest.approx(0.0, abs=1e-12)
    assert metrics["peak_speed_time_ratio"] == pytest.approx(0.5, abs=2e-3)
    assert metrics["peak_speed"] == pytest.approx(0.9375, rel=1e-4)
    movement_time = metrics["movement_time"]
    assert movement_time is not None
    assert 0.5 < movement_time < T  # onset/offset at 5 % of the peak speed


def test_human_likeness_uses_the_active_target_of_a_multi_target_task():
    log = StateLog.from_channels({"time": TIME, "tip": straight_reach()})
    task = Task(
        type="multi_target_reaching", params={"targets": [[9.0, 9.0], END.tolist()], "active": 1}
    )
    assert human_likeness(log, task)["max_path_deviation"] == pytest.approx(0.0, abs=1e-12)


def test_the_metric_set_applies_to_reaching_tasks_only():
    registry = Registry.from_plugins(reaching_plugin)
    assert [spec.name for spec in registry.metrics_for("reaching")] == ["human_likeness"]
    assert [spec.name for spec in registry.metrics_for("multi_target_reaching")] == [
        "human_likeness"
    ]
    assert registry.metrics_for("periodic_curve") == []


def test_the_batched_form_is_each_logs_human_likeness_bit_for_bit_across_time_grids():
    """Runs on the same k·dt times (numpy's non-uniform formula: k·dt steps differ in
    their last bits; the batched pass reuses the weights of the previous run's times),
    a uniform grid between them (dt a power of two: no weights), a different dt, a
    grid one ulp off in one step, and back: each run's values are `human_likeness` of
    its log, exactly."""
    from skelarm import RunBatch
    from skelarm_ctrl_reaching.metrics import human_likeness_batch

    K = 700
    k = np.arange(K)
    grids = [k * 0.002, k * 0.002, k * 0.002, k / 512.0, k * 0.002, k * 0.003, k * 0.002]
    nudged = k * 0.002
    nudged[300] = np.nextafter(nudged[300], 1.0)
    grids += [nudged, k * 0.002]
    rng = np.random.default_rng(3)
    time = np.stack(grids, axis=-1)
    A = time.shape[1]
    ends = rng.uniform(0.2, 0.6, (A, 2))
    tip = np.empty((K, 2, A))
    tasks = []
    for a in range(A):
        t = time[:, a]
        s = minimum_jerk(t, 0.05, 0.8 * t[-1])[:, None]
        wobble = 0.01 * np.sin(7.0 * t)[:, None] * [1.0, -1.0]
        tip[:, :, a] = START + s * (ends[a] - START) + wobble
        tasks.append(Task(type="reaching", target=ends[a], duration=float(t[-1])))
    batch = RunBatch(
        time=time, q=np.zeros((K, 2, A)), dq=np.zeros((K, 2, A)), tau=np.zeros((K, 2, A)),
        tip=tip, models=[None] * A,
    )  # fmt: skip
    values = human_likeness_batch(batch, tasks)
    for a in range(A):
        log = StateLog.from_channels({"time": time[:, a], "tip": tip[:, :, a]})
        expected = human_likeness(log, tasks[a])
        for name, value in expected.items():
            got = values[name][a]
            assert type(got) is type(value) and (got == value or got != got), (a, name)
            assert str(got) == str(value), (a, name, got, value)
