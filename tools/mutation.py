"""Mutation run: do the tests catch realistic one-line bugs in the kernel and the laws?

    nice uv run python tools/mutation.py            # every mutant
    nice uv run python tools/mutation.py --only 3,7 # some of them
    nice uv run python tools/mutation.py --list

Each mutant is a hand-written single-line change (``old`` → ``new``, which must occur
exactly once in its file) plus the tests that cover that code. For each one the
source tree of the mutated distribution is copied to a temporary directory, the change
applied there (the repository is never touched), and the tests run with that copy
first on ``PYTHONPATH``. A mutant is *killed* when the tests fail, *survived* when they
pass. The score is killed / (killed + survived); mutants marked ``equivalent`` (no
observable change) are listed but not counted. CPU-heavy: run it with ``nice``.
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


MUTANTS = [
    Mutant(
        KERNEL,
        "skelarm/simulate.py",
        "np.all(np.isfinite(q)) and np.all(np.isfinite(dq))",
        "np.all(np.isfinite(q))",
        (f"{KT}/test_run_edges.py",),
        "state check ignores dq",
    ),
    Mutant(
        KERNEL,
        "skelarm/simulate.py",
        "if not np.all(np.isfinite(tau)):",
        "if False:",
        (f"{KT}/test_cli.py", f"{KT}/test_scenario.py"),
        "no non-finite torque check",
    ),
    Mutant(
        KERNEL,
        "skelarm/simulate.py",
        "final_force = None if forces is None or forces.shape[0] == steps else forces[steps]",
        "final_force = None",
        (f"{KT}/test_run_edges.py",),
        "last f_ext row dropped",
    ),
    Mutant(
        KERNEL,
        "skelarm/simulate.py",
        "    return round(duration / dt)",
        "    return int(duration / dt)",
        (f"{KT}/test_scenario.py", f"{KT}/test_cli.py"),
        "step count floors",
    ),
    Mutant(
        KERNEL,
        "skelarm/recording.py",
        "if version > SCHEMA_VERSION:",
        "if version >= SCHEMA_VERSION:",
        (f"{KT}/test_run_edges.py",),
        "newest schema refused",
    ),
    Mutant(
        KERNEL,
        "skelarm/recording.py",
        "if info.compress_type != zipfile.ZIP_STORED:",
        "if False:",
        (f"{KT}/test_hostile_inputs.py",),
        "compressed members accepted",
    ),
    Mutant(
        KERNEL,
        "skelarm/recording.py",
        "if nbytes > member_size:",
        "if False:",
        (f"{KT}/test_hostile_inputs.py",),
        "npy header size not checked",
    ),
    Mutant(
        KERNEL,
        "skelarm/saving.py",
        "os.chmod(temp, mode if mode is not None else 0o666 & ~_current_umask())",
        "os.chmod(temp, 0o600)",
        (f"{KT}/test_saving.py",),
        "saved files 0600",
    ),
    Mutant(
        KERNEL,
        "skelarm/saving.py",
        "if not stat.S_ISREG(info.st_mode):",
        "if False:",
        (f"{KT}/test_saving.py",),
        "special files replaced",
    ),
    Mutant(
        KERNEL,
        "skelarm/saving.py",
        "if not force and not kind.recognise(target):",
        "if False:",
        (f"{KT}/test_saving.py",),
        "any file replaced",
    ),
    Mutant(
        KERNEL,
        "skelarm/saving.py",
        "if match is None or _pid_running(int(match.group(1))):",
        "if True:",
        (f"{KT}/test_saving.py",),
        "stale temporaries kept",
    ),
    Mutant(
        KERNEL,
        "skelarm/config.py",
        "if dt >= duration:",
        "if dt > duration:",
        (f"{KT}/test_hostile_inputs.py",),
        "dt == duration accepted",
    ),
    Mutant(
        KERNEL,
        "skelarm/config.py",
        "if link.mass == 0 and link.inertia == 0:",
        "if link.mass == 0 and link.inertia == 0 and i == 0:",
        (f"{KT}/test_hostile_inputs.py",),
        "massless link only checked first",
    ),
    Mutant(
        KERNEL,
        "skelarm/config.py",
        "    if steps > MAX_STEPS:",
        "    if steps > 10 * MAX_STEPS:",
        (f"{KT}/test_hostile_inputs.py",),
        "step bound 10x looser",
    ),
    Mutant(
        KERNEL,
        "skelarm/config.py",
        "if link.length > MAX_LENGTH:",
        "if link.length > 1e9:",
        (f"{KT}/test_hostile_inputs.py",),
        "length bound loose",
    ),
    Mutant(
        KERNEL,
        "skelarm/scenario.py",
        "    exact, skip = rerun_standard(recorded, registry=registry)",
        '    run = recorded.extra.get("run", {}); exact, skip = run.get("deterministic", True), run.get("volatile_channels", [])',
        (f"{KT}/test_plugin_faults.py",),
        "rerun --check trusts the log",
    ),
    Mutant(
        KERNEL,
        "skelarm/scenario.py",
        "    _refuse_named_files(config, source)\n",
        "\n",
        (f"{KT}/test_plugin_faults.py",),
        "log may name a file",
    ),
    Mutant(
        KERNEL,
        "skelarm/cli.py",
        "        if isinstance(code, bool) or not isinstance(code, int):",
        "        if False:",
        (f"{KT}/test_plugin_faults.py",),
        "non-int command result",
    ),
    Mutant(
        KERNEL,
        "skelarm/kinematics.py",
        "    y = np.sum(model.lengths * np.sin(theta), axis=-1)",
        "    y = np.sum(model.lengths * np.cos(theta), axis=-1)",
        (f"{KT}/test_dynamics_oracle.py",),
        "tip y uses cos",
    ),
    Mutant(
        "plugins/skelarm-tasks-reaching/src",
        "skelarm_tasks_reaching/reference.py",
        "    if model.num_joints > 2:",
        "    if model.num_joints > 3:",
        ("plugins/skelarm-tasks-reaching/tests",),
        "IK null-space acceleration term skipped on 3 joints",
    ),
    Mutant(
        "plugins/skelarm-ctrl-classic/src",
        "skelarm_ctrl_classic/controllers.py",
        "        return self.kp * e + self.kd * de",
        "        return self.kp * e - self.kd * de",
        ("plugins/skelarm-ctrl-classic/tests",),
        "PD damping sign flipped",
    ),
    Mutant(
        "plugins/skelarm-ctrl-classic/src",
        "skelarm_ctrl_classic/controllers.py",
        "        command = ddq_r + self.kd * de + self.kp * e",
        "        command = self.kd * de + self.kp * e",
        ("plugins/skelarm-ctrl-classic/tests",),
        "computed torque without the reference acceleration",
    ),
    Mutant(
        "plugins/skelarm-tasks-tracking/src",
        "skelarm_tasks_tracking/filters.py",
        "alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz / sample_rate)",
        "alpha = 1.0 - math.exp(-math.pi * cutoff_hz / sample_rate)",
        ("plugins/skelarm-tasks-tracking/tests/test_tracking_filter_edges.py",),
        "low-pass cutoff halved",
    ),
    Mutant(
        "plugins/skelarm-tasks-tracking/src",
        "skelarm_tasks_tracking/filters.py",
        "settings.cutoff_hz >= sample_rate / 2",
        "settings.cutoff_hz > sample_rate / 2",
        ("plugins/skelarm-tasks-tracking/tests/test_tracking_filter_edges.py",),
        "cutoff at Nyquist accepted",
    ),
]


def run_mutant(index: int, mutant: Mutant) -> str:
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
        done = subprocess.run(
            [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *mutant.tests],
            cwd=REPO,
            env=env,
            capture_output=True,
            text=True,
        )
        return "killed" if done.returncode != 0 else "survived"


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--only", help="comma-separated mutant numbers")
    parser.add_argument("--list", action="store_true", help="list the mutants and exit")
    args = parser.parse_args()
    chosen = range(len(MUTANTS)) if not args.only else [int(i) for i in args.only.split(",")]
    if args.list:
        for i in chosen:
            print(f"{i:3d}  {MUTANTS[i].file}: {MUTANTS[i].note}")
        return 0
    counts = {"killed": 0, "survived": 0}
    for i in chosen:
        mutant = MUTANTS[i]
        outcome = "equivalent" if mutant.equivalent else run_mutant(i, mutant)
        if outcome in counts:
            counts[outcome] += 1
        print(f"{i:3d}  {outcome:<10} {mutant.file}: {mutant.note}", flush=True)
    total = counts["killed"] + counts["survived"]
    score = 100.0 * counts["killed"] / total if total else 0.0
    print(f"killed {counts['killed']} of {total} non-equivalent mutants ({score:.0f} %)")
    return 0 if total and score >= 90.0 else 1


if __name__ == "__main__":
    sys.exit(main())
