"""Hostile files and values that escaped validation (issue 18 items 2, 4, 5, 6, 11).

Each attack is a real file on disk fed to the real entry points (``StateLog.load``,
``skelarm info/rerun/export-config/validate/run``): zip bombs, headers that declare
more than they hold, metadata nested past Python's recursion limit, run lengths that
would loop or allocate forever, sizes that break the solvers, link lists that made
validation quadratic. Every one must be a clean refusal (exit 2, a message naming the
file and key path), never a traceback.
"""

from __future__ import annotations

import io
import subprocess
import sys
import textwrap
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomli_w

from skelarm import ConfigError, Registry, StateLog, load_scenario
from skelarm.config import (
    MAX_LINKS,
    MAX_LOG_VALUES,
    MAX_PROBLEMS,
    MAX_STEPS,
    run_length_problems,
    skeleton_config,
    values_per_step,
)
from skelarm.recording import METADATA_KEY, LogFormatError
from skelarm.scenario import scenario_from_config
from skelarm.testing import CliResult

Cli = Callable[..., CliResult]
MakeConfig = Callable[..., dict[str, Any]]


def npy_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()


def metadata(frames: int = 3, **extra: Any) -> np.ndarray:
    meta = {
        "schema_version": 1,
        "producer": "attacker",
        "created_at": "2024-01-01T00:00:00+00:00",
        "frames": frames,
        "channel": [{"name": "time", "shape": []}],
        "extra": extra,
    }
    return np.frombuffer(tomli_w.dumps(meta).encode(), dtype=np.uint8)


def write_zip(path: Path, members: dict[str, bytes], compression: int = zipfile.ZIP_STORED) -> Path:
    with zipfile.ZipFile(path, "w", compression=compression) as archive:
        for name, data in members.items():
            archive.writestr(f"{name}.npy", data)
    return path


def expect_refused(path: Path, *fragments: str) -> str:
    with pytest.raises(LogFormatError) as caught:
        StateLog.load(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: not a skelarm log"), message
    for fragment in fragments:
        assert fragment in message, message
    return message


# -- zip bombs (item 2) ------------------------------------------------------------------------
def test_a_compressed_channel_is_refused_before_it_is_inflated(tmp_path: Path) -> None:
    # 64 MB of zeros deflate to about 64 KB: the loader must not inflate it.
    bomb = npy_bytes(np.zeros(8 * 2**20))
    path = write_zip(
        tmp_path / "bomb.sklog.npz",
        {"time": bomb, METADATA_KEY: npy_bytes(metadata(frames=8 * 2**20))},
        zipfile.ZIP_DEFLATED,
    )
    assert path.stat().st_size < 2**20
    expect_refused(path, "is compressed; skelarm logs are uncompressed")


def test_a_compressed_metadata_member_is_refused(tmp_path: Path) -> None:
    text = np.frombuffer(b"# " + b" " * (32 * 2**20) + b"\n", dtype=np.uint8)
    path = tmp_path / "metabomb.sklog.npz"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("time.npy", npy_bytes(np.zeros(3)))
        archive.writestr(f"{METADATA_KEY}.npy", npy_bytes(text), zipfile.ZIP_DEFLATED)
    assert path.stat().st_size < 2**20
    expect_refused(path, f"{METADATA_KEY}.npy' is compressed")


def test_a_header_declaring_more_than_its_member_holds_is_refused(tmp_path: Path) -> None:
    # A stored member whose .npy header claims 10^10 floats (80 GB) but holds 24 bytes.
    real = npy_bytes(np.zeros(3))
    forged = real.replace(b"(3,)", b"(10000000000,)".ljust(4))
    header_len = int.from_bytes(real[8:10], "little")
    # Keep the header length consistent: re-pad the dict to the original length.
    head = forged[10 : 10 + header_len + len(forged) - len(real)].rstrip(b" \n")
    head = head.ljust(header_len - 1) + b"\n"
    forged = real[:10] + head + real[10 + header_len :]
    path = write_zip(
        tmp_path / "forged.sklog.npz", {"time": forged, METADATA_KEY: npy_bytes(metadata())}
    )
    expect_refused(path, "declares shape (10000000000,)", "in a member of")


def test_metadata_larger_than_the_limit_is_refused(tmp_path: Path) -> None:
    huge = np.frombuffer(b"#" * (17 * 2**20) + b"\n", dtype=np.uint8)
    path = write_zip(
        tmp_path / "bigmeta.sklog.npz",
        {"time": npy_bytes(np.zeros(3)), METADATA_KEY: npy_bytes(huge)},
    )
    expect_refused(path, "metadata of", "at most 16777216")


def test_a_pickled_member_is_refused_and_never_unpickled(tmp_path: Path) -> None:
    buffer = io.BytesIO()
    np.save(buffer, np.array([{"x": 1}], dtype=object), allow_pickle=True)
    path = write_zip(
        tmp_path / "pickle.sklog.npz",
        {"time": buffer.getvalue(), METADATA_KEY: npy_bytes(metadata())},
    )
    expect_refused(path, "holds Python objects")


# -- hostile metadata (item 4) -------------------------------------------------------------------
def test_metadata_nested_past_the_recursion_limit_is_refused(tmp_path: Path) -> None:
    text = (
        'schema_version = 1\nproducer = "x"\ncreated_at = "x"\nframes = 0\n'
        "[extra]\nbomb = " + "[" * 5000 + "]" * 5000 + "\n"
    )
    meta = np.frombuffer(text.encode(), dtype=np.uint8)
    path = write_zip(tmp_path / "deep.sklog.npz", {METADATA_KEY: npy_bytes(meta)})
    expect_refused(path, "nests more than 32 levels")


def test_metadata_nested_deeper_than_the_bound_is_refused_with_its_key(tmp_path: Path) -> None:
    text = (
        'schema_version = 1\nproducer = "x"\ncreated_at = "x"\nframes = 0\n'
        "[extra]\nbomb = " + "[" * 40 + "]" * 40 + "\n"
    )
    meta = np.frombuffer(text.encode(), dtype=np.uint8)
    path = write_zip(tmp_path / "deep.sklog.npz", {METADATA_KEY: npy_bytes(meta)})
    expect_refused(path, "nests more than 32 levels (at extra.bomb.0.0")


@pytest.mark.parametrize("command", ["info", "rerun", "export-config"])
def test_every_log_command_refuses_a_bomb_with_exit_2(
    skelarm_cli: Cli, plugin_registry: Registry, tmp_path: Path, command: str
) -> None:
    path = write_zip(
        tmp_path / "bomb.sklog.npz",
        {"time": npy_bytes(np.zeros(2**20)), METADATA_KEY: npy_bytes(metadata(2**20))},
        zipfile.ZIP_DEFLATED,
    )
    args = ["-o", str(tmp_path / "x.toml")] if command == "export-config" else []
    result = skelarm_cli(command, path, *args)
    assert result.exit_code == 2
    assert "is compressed" in result.stderr
    assert "Traceback" not in result.stderr


# -- values that escaped validation (item 5, 11) ---------------------------------------------------
def _nested(depth: int) -> Any:
    value: Any = 1.0
    for _ in range(depth):
        value = [value]
    return value


BAD_VALUES: list[tuple[str, dict[str, Any], str]] = [
    ("task-duration-1e300", {"task": {"duration": 1e300}}, "[task].duration is 1e+300 s"),
    (
        "simulator-duration-1e12",
        {"simulator": {"duration": 1e12}},
        "[simulator].duration is 1e+12 s",
    ),
    ("dt-1e-300", {"simulator": {"dt": 1e-300}}, "steps per run"),
    ("dt-not-below-duration", {"simulator": {"dt": 0.2}}, "[simulator].dt must be smaller than"),
    ("link-length-1e6", {"link0": {"length": 1e6}}, "[skeleton.link][0].length must be <= 1000 m"),
    ("base-length-1e9", {"skeleton_extra": {"base_length": 1e9}}, "base_length must be <= 1000 m"),
    (
        "massless-link",
        {"link1": {"mass": 0.0, "inertia": 0.0}},
        "[skeleton.link][1] has zero mass and zero inertia",
    ),
]


def _apply(config: dict[str, Any], change: dict[str, Any]) -> dict[str, Any]:
    for key, table in change.items():
        if key.startswith("link"):
            config["skeleton"]["link"][int(key[4:])].update(table)
        elif key == "skeleton_extra":
            config["skeleton"].update(table)
        else:
            config.setdefault(key, {}).update(table)
    return config


@pytest.mark.parametrize(
    ("change", "expected"), [c[1:] for c in BAD_VALUES], ids=[c[0] for c in BAD_VALUES]
)
@pytest.mark.parametrize("command", ["validate", "run"])
def test_values_that_escaped_validation_are_config_errors(
    plugin_registry: Registry,
    skelarm_cli: Cli,
    make_config: MakeConfig,
    write_toml: Callable[..., Path],
    change: dict[str, Any],
    expected: str,
    command: str,
) -> None:
    path = write_toml("bad.toml", _apply(make_config(), change))
    result = skelarm_cli(command, path)
    output = result.stdout + result.stderr
    assert result.exit_code == 2, output
    assert f"{path}: " in output and expected in output, output
    assert "Traceback" not in output


def test_arrays_nested_496_deep_are_a_config_error(
    plugin_registry: Registry, skelarm_cli: Cli, scenario_file: Path
) -> None:
    text = scenario_file.read_text().replace("q = [", "qq = [", 1)
    scenario_file.write_text(text + "\n[extra_bomb]\nv = " + "[" * 496 + "1.0" + "]" * 496 + "\n")
    result = skelarm_cli("validate", scenario_file)
    assert result.exit_code == 2
    assert "nests arrays or tables too deeply" in result.stdout
    assert "Traceback" not in result.stdout + result.stderr


def test_arrays_nested_past_the_bound_name_their_key(
    plugin_registry: Registry, make_config: MakeConfig, write_toml: Callable[..., Path]
) -> None:
    config = make_config()
    config["initial"]["q"] = _nested(40)
    path = write_toml("deep.toml", config)
    with pytest.raises(ConfigError, match=r"\[initial\.q\]\[0\]\[0\].*nests more than 32 levels"):
        load_scenario(path)


def test_a_python_dict_nested_past_the_recursion_limit_names_its_key(
    plugin_registry: Registry, make_config: MakeConfig
) -> None:
    # No TOML parser stands in front of scenario_from_config: 600 levels used to end in
    # a RecursionError while the config was copied.
    config = make_config()
    deep: dict[str, Any] = {}
    node = deep
    for _ in range(600):
        node["a"] = {}
        node = node["a"]
    config["controller"]["extra"] = deep
    with pytest.raises(
        ConfigError, match=r"\[controller\.extra(\.a)+\].*nests more than 32 levels"
    ):
        scenario_from_config(config, registry=plugin_registry)


def test_an_overridden_run_length_is_bounded_too(
    plugin_registry: Registry, skelarm_cli: Cli, scenario_file: Path
) -> None:
    result = skelarm_cli("run", scenario_file, "--duration", "1e9")
    assert result.exit_code == 2
    assert f"at most {MAX_STEPS:,} steps per run" in result.stderr
    # The flag set [task].duration: the message blames the flag, not the file's key.
    assert result.stderr.startswith("--duration: [task].duration is 1e+09 s")
    result = skelarm_cli("run", scenario_file, "--dt", "1e-300")
    assert result.exit_code == 2
    assert "steps per run" in result.stderr


def test_the_step_bound_holds_at_its_boundary_below_the_log_size_bound() -> None:
    # 3e6 two-joint steps would record 5.4e7 numbers, under MAX_LOG_VALUES: only the step
    # bound refuses them. At exactly MAX_STEPS steps the run is allowed.
    paths = {"duration_path": ("task", "duration"), "dt_path": ("simulator", "dt")}
    per_step = values_per_step(2)
    assert 3_000_000 * per_step < MAX_LOG_VALUES
    dt = 0.0025  # exact in binary, so duration / dt is exact too
    assert run_length_problems(MAX_STEPS * dt, dt, per_step, **paths) == []
    (problem,) = run_length_problems((MAX_STEPS + 4) * dt, dt, per_step, **paths)
    assert problem.path == ("task", "duration")
    assert f"at most {MAX_STEPS:,} steps per run" in problem.message
    (problem,) = run_length_problems(3_000_000 * dt, dt, per_step, **paths)
    assert "3e+06 steps" in problem.message


def test_a_tiny_duration_override_says_what_is_wrong(
    plugin_registry: Registry, skelarm_cli: Cli, scenario_file: Path
) -> None:
    result = skelarm_cli("run", scenario_file, "--duration", "1e-300")
    assert result.exit_code == 2
    assert "[simulator].dt must be smaller than the run duration (1e-300 s)" in result.stderr


# -- quadratic validation (item 6) ----------------------------------------------------------------
def test_sixteen_thousand_links_are_one_problem(
    plugin_registry: Registry,
    skelarm_cli: Cli,
    make_config: MakeConfig,
    write_toml: Callable[..., Path],
) -> None:
    config = make_config()
    config["skeleton"]["link"] = [1] * 16_000  # 16,000 non-table entries, ~50 KB
    config.pop("initial")
    path = write_toml("many.toml", config)
    result = skelarm_cli("validate", path)
    assert result.exit_code == 2
    assert f"[skeleton].link has 16000 links, at most {MAX_LINKS} allowed" in result.stdout


def test_a_list_of_bad_links_reports_a_capped_list_of_problems() -> None:
    config = {"skeleton": {"link": [1] * MAX_LINKS}}
    with pytest.raises(ConfigError) as caught:
        skeleton_config(config)
    problems = caught.value.problems
    assert len(problems) == MAX_PROBLEMS
    assert str(problems[0]) == "[skeleton.link][0] must be a table, got 1 (int)"
    assert caught.value.more == MAX_LINKS - MAX_PROBLEMS
    assert str(caught.value).endswith(
        f"... and {MAX_LINKS - MAX_PROBLEMS} more problems (fix the ones above first)"
    )


_COUNT_OUTERMOST = textwrap.dedent(
    """
    import sys
    from skelarm import config
    from skelarm.config import Problem
    n = int(sys.argv[1])
    calls = 0
    class Path(tuple):
        def __eq__(self, other):
            global calls
            calls += 1
            return tuple.__eq__(self, other)
        __hash__ = tuple.__hash__
    problems = [Problem(Path(("skeleton", "link", i)), "bad") for i in range(n)]
    config._outermost(problems)
    print(calls)
    """
)


def test_dropping_nested_problems_is_linear() -> None:
    # Count path comparisons (not time): quadratic code compares every pair.
    counts = [
        int(
            subprocess.run(
                [sys.executable, "-c", _COUNT_OUTERMOST, str(n)],
                capture_output=True,
                text=True,
                check=True,
            ).stdout
        )
        for n in (500, 1000)
    ]
    assert counts[1] <= 2.2 * max(counts[0], 1)


def test_validate_json_reports_problems_for_scripts(
    plugin_registry: Registry,
    skelarm_cli: Cli,
    scenario_file: Path,
    make_config: MakeConfig,
    write_toml: Callable[..., Path],
) -> None:
    import json

    config = make_config()
    config["skeleton"]["link"][1]["mass"] = -1.0
    bad = write_toml("bad.toml", config)
    result = skelarm_cli("validate", "--json", scenario_file, bad)
    assert result.exit_code == 2
    report = json.loads(result.stdout)
    assert report["valid"] is False
    good, broken = report["files"]
    assert good["ok"] and good["task"] == "goal_pose" and good["controller"] == "pd_test"
    assert broken["ok"] is False and broken["file"] == str(bad)
    assert broken["problems"] == [
        {"path": "[skeleton.link][1].mass", "message": "must be >= 0, got -1.0"}
    ]
