"""Benchmark of the kernel's dynamics against Pinocchio (a script; pytest does not collect it).

    uv run python tests/benchmarks/kernel.py

Prints per-call times of skelarm's `rnea`, `mass_matrix`, `forward_dynamics` beside
Pinocchio's rnea, crba, aba on the same planar chain for n = 2, 8, 32, then a
1000-step computed-torque loop on the seed two-link arm written once with each
library. Times are medians over repeats of tight time.perf_counter loops, ours and
Pinocchio's interleaved so that a change of machine load hits both; a ratio is the
median of the per-repeat ratios. Targets (DESIGN.md "Performance"): each kernel call
within 2x of Pinocchio; the loop faster than Pinocchio's.
"""

from __future__ import annotations

import importlib.util
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import numba
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from skelarm import kernels
from skelarm.dynamics import (
    forward_dynamics,
    mass_matrix,
    rnea,
    semi_implicit_euler_step,
)
from skelarm.model import ArmModel

FloatArray = NDArray[np.float64]

REPO = Path(__file__).resolve().parents[2]
CALL_TARGET = 2.0  # ours / pinocchio per kernel call
LOOP_TARGET = 1.0  # ours / pinocchio for the whole control loop

# The 1000-step computed-torque loop (seed two-link arm, hold a fixed pose).
STEPS = 1000
DT = 0.002
KP = 200.0
KD = 30.0
Q_START = np.deg2rad([34.4, 57.3])
Q_TARGET = np.deg2rad([10.0, 80.0])


def _load_chain_helper() -> ModuleType:
    # The Pinocchio builder the oracle tests use; test directories are not packages.
    path = REPO / "packages" / "skelarm" / "tests" / "pinocchio_chain.py"
    spec = importlib.util.spec_from_file_location("skelarm_tests_pinocchio_chain", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


chain_helper = _load_chain_helper()


def seed_two_link() -> ArmModel:
    """The seed arm: link 1 (1.0 m, 1.0 kg, 0.1 kg·m²), link 2 (0.8 m, 0.8 kg, 0.05 kg·m²)."""
    return ArmModel.from_links(
        lengths=[1.0, 0.8], masses=[1.0, 0.8], inertias=[0.1, 0.05], com=[[0.5, 0.0], [0.4, 0.0]]
    )


def bench_chain(n: int) -> ArmModel:
    """A reproducible n-link chain with COMs off the link axis and a base link."""
    rng = np.random.default_rng(n)
    lengths = rng.uniform(0.2, 1.0, n)
    com = np.column_stack([0.5 * lengths, rng.uniform(-0.1, 0.1, n)])
    return ArmModel.from_links(
        lengths, rng.uniform(0.5, 2.0, n), rng.uniform(0.01, 0.2, n), com, base_length=0.3
    )


def _mean_call_seconds(fn: Callable[[], object], inner: int) -> float:
    start = time.perf_counter()
    for _ in range(inner):
        fn()
    return (time.perf_counter() - start) / inner


def paired_seconds(
    ours: Callable[[], object], theirs: Callable[[], object], *, inner: int, repeats: int = 31
) -> tuple[float, float, float]:
    """Per-call medians (ours, theirs) and the median of the per-repeat ratios.

    Each repeat times ``inner`` back-to-back calls of one and then of the other, so a
    change of machine load hits both sides of a ratio alike.
    """
    samples = []
    for _ in range(repeats):
        samples.append((_mean_call_seconds(ours, inner), _mean_call_seconds(theirs, inner)))
    return (
        statistics.median(a for a, _ in samples),
        statistics.median(b for _, b in samples),
        statistics.median(a / b for a, b in samples),
    )


Call = Callable[[], object]


def kernel_rows(n: int) -> list[tuple[str, Call, Call]]:
    """(label, ours, pinocchio's) for one n-link chain with gravity, numba warmed up."""
    gravity = np.array([0.0, -9.81])
    model = bench_chain(n)
    chain = chain_helper.planar_chain(model, gravity)
    data = chain.createData()
    rng = np.random.default_rng(100 + n)
    q, dq, ddq = (np.ascontiguousarray(rng.uniform(-1.0, 1.0, n)) for _ in range(3))
    # First calls compile (or load numba's cache); keep them out of the timings.
    tau = rnea(model, q, dq, ddq, gravity=gravity)
    mass_matrix(model, q)
    forward_dynamics(model, q, dq, tau, gravity=gravity)
    return [
        (
            "rnea             vs pin.rnea",
            lambda: rnea(model, q, dq, ddq, gravity=gravity),
            lambda: pin.rnea(chain, data, q, dq, ddq),
        ),
        (
            "mass_matrix      vs pin.crba",
            lambda: mass_matrix(model, q),
            lambda: pin.crba(chain, data, q),
        ),
        (
            "forward_dynamics vs pin.aba",
            lambda: forward_dynamics(model, q, dq, tau, gravity=gravity),
            lambda: pin.aba(chain, data, q, dq, tau),
        ),
    ]


def kernel_table() -> list[bool]:
    """Print our per-call times beside Pinocchio's; return whether each row met its target."""
    met = []
    header = f"{'call':<30} {'n':>3} {'ours (us)':>10} {'pin (us)':>10} {'ratio':>7}"
    print(f"{header}  target <= {CALL_TARGET}")
    for n in (2, 8, 32):
        inner = 2000 if n < 32 else 500
        for label, ours, theirs in kernel_rows(n):
            t_ours, t_pin, ratio = paired_seconds(ours, theirs, inner=inner)
            ok = ratio <= CALL_TARGET
            met.append(ok)
            print(
                f"{label:<30} {n:>3} {t_ours * 1e6:>10.2f} {t_pin * 1e6:>10.2f} {ratio:>7.2f}"
                f"  {'ok' if ok else 'MISSED'}"
            )
    return met


# The control law τ = M(q)(Kp e − Kd q̇) + h(q, q̇) is written as one inverse-dynamics
# call, rnea(q, q̇, a) = M a + h, with both libraries (that is how a computed-torque
# law is evaluated in practice, and each library gets its single cheapest call).
def computed_torque_ours(model: ArmModel) -> tuple[FloatArray, FloatArray]:
    """skelarm from Python: the law by rnea, the plant by forward_dynamics + Euler in numpy."""
    q = Q_START.copy()
    dq = np.zeros(2)
    for _ in range(STEPS):
        tau = rnea(model, q, dq, KP * (Q_TARGET - q) - KD * dq)
        ddq = forward_dynamics(model, q, dq, tau)
        dq = dq + ddq * DT
        q = q + dq * DT
    return q, dq


def computed_torque_pinocchio(chain: pin.Model, data: pin.Data) -> tuple[FloatArray, FloatArray]:
    """The same loop with Pinocchio: the law by pin.rnea, the plant by pin.aba + Euler."""
    q = Q_START.copy()
    dq = np.zeros(2)
    for _ in range(STEPS):
        tau = pin.rnea(chain, data, q, dq, KP * (Q_TARGET - q) - KD * dq)
        ddq = pin.aba(chain, data, q, dq, tau)
        dq = dq + ddq * DT
        q = q + dq * DT
    return q, dq


def computed_torque_fused_step(model: ArmModel) -> tuple[FloatArray, FloatArray]:
    """skelarm from Python with the plant stepped by `semi_implicit_euler_step`."""
    q = Q_START.copy()
    dq = np.zeros(2)
    for _ in range(STEPS):
        tau = rnea(model, q, dq, KP * (Q_TARGET - q) - KD * dq)
        q, dq = semi_implicit_euler_step(model, q, dq, tau, DT, enforce_limits=False)
    return q, dq


@numba.njit(cache=True)
def _compiled_loop(P, q, dq, q_target, kp, kd, dt, steps):  # type: ignore[no-untyped-def]
    n = q.shape[0]
    zero2 = np.zeros(2)
    mu = np.zeros(n)
    a = np.empty(n)
    tau = np.empty(n)
    q_next = np.empty(n)
    dq_next = np.empty(n)
    for _ in range(steps):
        for i in range(n):
            a[i] = kp * (q_target[i] - q[i]) - kd * dq[i]
        kernels.rnea_into(P, q, dq, a, zero2, zero2, mu, tau)
        kernels.step_into(P, q, dq, tau, dt, zero2, zero2, mu, False, q_next, dq_next)
        q, q_next = q_next, q
        dq, dq_next = dq_next, dq
    return q, dq


def computed_torque_compiled(model: ArmModel) -> tuple[FloatArray, FloatArray]:
    """The whole loop compiled with numba, calling `skelarm.kernels` (DESIGN's fast path)."""
    return _compiled_loop(  # type: ignore[no-any-return]
        model.packed, Q_START.copy(), np.zeros(2), Q_TARGET, KP, KD, DT, STEPS
    )


def loop_table() -> bool:
    """Time the control loops against Pinocchio's, print ratios and end-state differences."""
    model = seed_two_link()
    chain = chain_helper.planar_chain(model)
    data = chain.createData()
    pinocchio_loop = lambda: computed_torque_pinocchio(chain, data)  # noqa: E731
    q_pin, dq_pin = pinocchio_loop()
    rows = [
        ("compiled loop (numba + skelarm.kernels)", computed_torque_compiled),
        ("Python loop, rnea + forward_dynamics", computed_torque_ours),
        ("Python loop, rnea + semi_implicit_euler_step", computed_torque_fused_step),
    ]
    print()
    print(f"computed-torque loop, {STEPS} steps, dt {DT} s, seed two-link arm")
    print(f"  {'pinocchio (Python loop, pin.rnea + pin.aba)':<46} ", end="")
    t_pin_alone, _, _ = paired_seconds(pinocchio_loop, pinocchio_loop, inner=1)
    print(f"{t_pin_alone * 1e3:8.3f} ms")
    ratios = []
    for label, loop in rows:
        loop(model)  # warm-up (numba)
        t_ours, _, ratio = paired_seconds(lambda loop=loop: loop(model), pinocchio_loop, inner=1)
        q, dq = loop(model)
        difference = max(np.abs(q - q_pin).max(), np.abs(dq - dq_pin).max())
        ratios.append(ratio)
        print(
            f"  {label:<46} {t_ours * 1e3:8.3f} ms   ratio {ratio:6.3f}"
            f"   max |Δ final state| vs pinocchio {difference:.1e}"
        )
    ok = ratios[0] <= LOOP_TARGET
    print(f"  target: loop ratio <= {LOOP_TARGET} -> {'ok' if ok else 'MISSED'} (compiled loop)")
    print(f"  final q {np.round(q_pin, 6)}, target q {np.round(Q_TARGET, 6)}")
    return ok


def main() -> None:
    """Run both tables and summarise which targets were met."""
    print(f"pinocchio {pin.__version__}, numpy {np.__version__}")
    met = kernel_table()
    loop_ok = loop_table()
    print()
    print(f"kernel calls within {CALL_TARGET}x: {sum(met)}/{len(met)}; loop target met: {loop_ok}")


if __name__ == "__main__":
    main()
