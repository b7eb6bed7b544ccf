"""Mutation run: do the tests catch realistic one-line bugs in the kernel and the laws?

    nice uv run python tools/mutation.py            # every mutant
    nice uv run python tools/mutation.py --only 3,7 # some of them
    nice uv run python tools/mutation.py --list

Each mutant is a hand-written single-line change (``old`` → ``new``, which must occur
exactly once in its file) plus the tests that cover that code. For each one the
source tree of the mutated distribution is copied to a temporary directory, the change
applied there (the repository is never touched), and the tests run with that copy
first on ``PYTHONPATH``. A mutant is *killed* when the tests fail, *survived* when they
pass. A mutant whose tests have not finished after ``--timeout`` seconds is *timeout*:
the bug made the suite hang (a save that blocks on a FIFO, say), which a user would
notice, so it counts as killed. The score is (killed + timeout) / all counted;
mutants marked ``equivalent`` (no observable change) are listed but not counted.
CPU-heavy: run it with ``nice``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
KERNEL = "packages/skelarm/src"
KT = "packages/skelarm/tests"


@dataclass(frozen=True)
class Mutant:
    src: str  # source root that is copied (goes first on PYTHONPATH)
    file: str  # path under ``src``
    old: str
    new: str
    tests: tuple[str, ...]
    note: str
    equivalent: bool = False


CLI = f"{KT}/test_cli.py"
HOSTILE = f"{KT}/test_hostile_inputs.py"
SAVING = f"{KT}/test_saving.py"
FAULTS = f"{KT}/test_plugin_faults.py"
EDGES = f"{KT}/test_run_edges.py"
COMPILED = f"{KT}/test_compiled_runs.py"
CLASSIC = "plugins/skelarm-ctrl-classic"
REACHING = "plugins/skelarm-tasks-reaching"
TRACKING = "plugins/skelarm-tasks-tracking"


def _m(
    src: str, file: str, old: str, new: str, tests: tuple[str, ...], note: str, **kw: bool
) -> Mutant:
    return Mutant(src, file, old, new, tests, note, **kw)


MUTANTS = [
    # Equivalent: semi-implicit Euler integrates q from the new dq, so a non-finite dq
    # always makes q non-finite too (or is zeroed by the hard stop); no test can tell.
    _m(
        KERNEL,
        "skelarm/simulate.py",
        "np.all(np.isfinite(q)) and np.all(np.isfinite(dq))",
        "np.all(np.isfinite(q))",
        (EDGES,),
        "state check ignores dq",
        equivalent=True,
    ),
    _m(
        KERNEL,
        "skelarm/simulate.py",
        "if not np.all(np.isfinite(tau)):",
        "if False:",
        (f"{CLI}::test_a_diverging_run_exits_1_and_saves_the_frames_so_far",),
        "no non-finite torque check",
    ),
    _m(
        KERNEL,
        "skelarm/simulate.py",
        "final_force = None if forces is None or forces.shape[0] == steps else forces[steps]",
        "final_force = None",
        (EDGES,),
        "last f_ext row dropped",
    ),
    _m(
        KERNEL,
        "skelarm/simulate.py",
        "    return round(duration / dt)",
        "    return int(duration / dt)",
        (f"{KT}/test_scenario.py", EDGES),
        "step count floors",
    ),
    _m(
        KERNEL,
        "skelarm/recording.py",
        "if version > SCHEMA_VERSION:",
        "if version >= SCHEMA_VERSION:",
        (EDGES,),
        "newest schema refused",
    ),
    _m(
        KERNEL,
        "skelarm/recording.py",
        "if info.compress_type != zipfile.ZIP_STORED:",
        "if False:",
        (HOSTILE,),
        "compressed members accepted",
    ),
    _m(
        KERNEL,
        "skelarm/recording.py",
        "if nbytes > member_size:",
        "if False:",
        (HOSTILE,),
        "npy header size not checked",
    ),
    _m(
        KERNEL,
        "skelarm/saving.py",
        "os.chmod(temp, mode if mode is not None else 0o666 & ~_current_umask())",
        "os.chmod(temp, 0o600)",
        (SAVING,),
        "saved files 0600",
    ),
    _m(
        KERNEL,
        "skelarm/saving.py",
        "if not stat.S_ISREG(info.st_mode):",
        "if False:",
        (SAVING,),
        "special files replaced",
    ),
    _m(
        KERNEL,
        "skelarm/saving.py",
        "if not force and not kind.recognise(target):",
        "if False:",
        (SAVING,),
        "any file replaced",
    ),
    _m(
        KERNEL,
        "skelarm/saving.py",
        "if match is None or _pid_running(int(match.group(1))):",
        "if True:",
        (SAVING,),
        "stale temporaries kept",
    ),
    _m(
        KERNEL,
        "skelarm/config.py",
        "if dt >= duration:",
        "if dt > duration:",
        (HOSTILE,),
        "dt == duration accepted",
    ),
    _m(
        KERNEL,
        "skelarm/config.py",
        "if link.mass == 0 and link.inertia == 0:",
        "if link.mass == 0 and link.inertia == 0 and i == 0:",
        (HOSTILE,),
        "massless link only checked first",
    ),
    _m(
        KERNEL,
        "skelarm/config.py",
        "    if steps > MAX_STEPS:",
        "    if steps > 10 * MAX_STEPS:",
        (HOSTILE,),
        "step bound 10x looser",
    ),
    _m(
        KERNEL,
        "skelarm/config.py",
        "if link.length > MAX_LENGTH:",
        "if link.length > 1e9:",
        (HOSTILE,),
        "length bound loose",
    ),
    _m(
        KERNEL,
        "skelarm/scenario.py",
        "    exact, skip = rerun_standard(recorded, registry=registry)",
        '    run = recorded.extra.get("run", {}); exact, skip = run.get("deterministic", True), '
        'run.get("volatile_channels", [])',
        (FAULTS,),
        "rerun --check trusts the log",
    ),
    _m(
        KERNEL,
        "skelarm/scenario.py",
        "    _refuse_named_files(config, source)\n",
        "\n",
        (FAULTS,),
        "log may name a file",
    ),
    _m(
        KERNEL,
        "skelarm/cli.py",
        "        if isinstance(code, bool) or not isinstance(code, int):",
        "        if False:",
        (f"{FAULTS}::test_a_command_returning_a_non_int_is_reported",),
        "non-int command result",
    ),
    # The compiled run loop (the default path of run_scenario).
    _m(
        KERNEL,
        "skelarm/compiled.py",
        "            if not math.isfinite(tau[i]):",
        "            if False:",
        (COMPILED,),
        "compiled loop: no non-finite torque check",
    ),
    _m(
        KERNEL,
        "skelarm/compiled.py",
        "    end = k_stop + 1 if k_stop == steps else k_stop",
        "    end = k_stop",
        (COMPILED,),
        "compiled loop: final frame not recorded",
    ),
    _m(
        KERNEL,
        "skelarm/compiled.py",
        "        if raised[0] != 0.0:\n            return 3, k",
        "        if False:\n            return 3, k",
        (COMPILED,),
        "compiled loop: a raising law runs on",
    ),
    _m(
        KERNEL,
        "skelarm/kinematics.py",
        "    y = np.sum(model.lengths * np.sin(theta), axis=-1)",
        "    y = np.sum(model.lengths * np.cos(theta), axis=-1)",
        (f"{KT}/test_dynamics_oracle.py",),
        "tip y uses cos",
    ),
    _m(
        f"{REACHING}/src",
        "skelarm_tasks_reaching/reference.py",
        "    if model.num_joints > 2:",
        "    if model.num_joints > 3:",
        (f"{REACHING}/tests/test_reaching_three_joint.py",),
        "IK null-space acceleration term skipped on 3 joints",
    ),
    _m(
        f"{CLASSIC}/src",
        "skelarm_ctrl_classic/laws.py",
        "        tau[i] = params[i] * work[3 * n + i] + params[n + i] * work[4 * n + i]",
        "        tau[i] = params[i] * work[3 * n + i] - params[n + i] * work[4 * n + i]",
        (f"{CLASSIC}/tests/test_classic_controllers.py",),
        "joint PD damping sign flipped",
    ),
    _m(
        f"{CLASSIC}/src",
        "skelarm_ctrl_classic/laws.py",
        "command[i] = work[2 * n + i] + params[n + i] * work[4 * n + i]",
        "command[i] = params[n + i] * work[4 * n + i]",
        (f"{CLASSIC}/tests/test_classic_controllers.py",),
        "computed torque drops the reference acceleration",
    ),
    _m(
        f"{CLASSIC}/src",
        "skelarm_ctrl_classic/laws.py",
        "        e = q_r[i] - q[i]",
        "        e = q[i] - q_r[i]",
        (f"{CLASSIC}/tests/test_classic_controllers.py",),
        "joint error sign flipped",
    ),
    _m(
        f"{TRACKING}/src",
        "skelarm_tasks_tracking/filters.py",
        "alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz / sample_rate)",
        "alpha = 1.0 - math.exp(-math.pi * cutoff_hz / sample_rate)",
        (f"{TRACKING}/tests/test_tracking_filter_edges.py",),
        "low-pass cutoff halved",
    ),
    _m(
        f"{TRACKING}/src",
        "skelarm_tasks_tracking/filters.py",
        "settings.cutoff_hz >= sample_rate / 2",
        "settings.cutoff_hz > sample_rate / 2",
        (f"{TRACKING}/tests/test_tracking_filter_edges.py",),
        "cutoff at Nyquist accepted",
    ),
]


def run_mutant(mutant: Mutant, timeout: float) -> str:
    with tempfile.TemporaryDirectory(prefix="skelarm-mutant-") as tmp:
        copy = Path(tmp) / "src"
        shutil.copytree(REPO / mutant.src, copy, ignore=shutil.ignore_patterns("__pycache__"))
        target = copy / mutant.file
        text = target.read_text()
        if text.count(mutant.old) != 1:
            return f"stale ({text.count(mutant.old)} matches)"
        target.write_text(text.replace(mutant.old, mutant.new))
        env = {
            **os.environ,
            "PYTHONPATH": os.pathsep.join([str(copy), os.environ.get("PYTHONPATH", "")]),
        }
        env["PYTHONDONTWRITEBYTECODE"] = "1"
        try:
            done = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "pytest",
                    "-x",
                    "-q",
                    "-p",
                    "no:cacheprovider",
                    *mutant.tests,
                ],
                cwd=REPO,
                env=env,
                capture_output=True,
                text=True,
                timeout=timeout,
            )
        except subprocess.TimeoutExpired:
            return "timeout"
        return "killed" if done.returncode != 0 else "survived"


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__,
        epilog="examples:\n"
        "  nice uv run python tools/mutation.py --list\n"
        "  nice uv run python tools/mutation.py --only 3,7 --timeout 600\n"
        "\n"
        "exit codes: 0 the score is at least 90 % (or --list), 1 below 90 %, 2 bad usage.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--only", help="comma-separated mutant numbers")
    parser.add_argument("--list", action="store_true", help="list the mutants and exit")
    parser.add_argument(
        "--timeout",
        type=float,
        default=900.0,
        metavar="S",
        help="seconds before a mutant's tests count as hung (killed); default 900",
    )
    args = parser.parse_args()
    chosen = range(len(MUTANTS)) if not args.only else [int(i) for i in args.only.split(",")]
    if args.list:
        for i in chosen:
            print(f"{i:3d}  {MUTANTS[i].file}: {MUTANTS[i].note}")
        return 0
    counts = {"killed": 0, "timeout": 0, "survived": 0}
    for i in chosen:
        mutant = MUTANTS[i]
        outcome = "equivalent" if mutant.equivalent else run_mutant(mutant, args.timeout)
        if outcome in counts:
            counts[outcome] += 1
        print(f"{i:3d}  {outcome:<10} {mutant.file}: {mutant.note}", flush=True)
    caught = counts["killed"] + counts["timeout"]
    total = caught + counts["survived"]
    score = 100.0 * caught / total if total else 0.0
    print(
        f"caught {caught} of {total} non-equivalent mutants ({score:.0f} %;"
        f" {counts['timeout']} by timeout)"
    )
    return 0 if total and score >= 90.0 else 1


if __name__ == "__main__":
    sys.exit(main())
