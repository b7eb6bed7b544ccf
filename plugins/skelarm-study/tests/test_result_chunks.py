"""A study's chunk files: the rows read back are the rows written, old JSON chunks too."""

from __future__ import annotations

import hashlib
import json
import math
import struct
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skelarm import Registry
from skelarm.config import ConfigError
from skelarm_study import read_table, run_study, study_from_config
from skelarm_study.store import CHUNK_SUFFIX, ResultStore, decode_rows, encode_rows


def _same(a: Any, b: Any) -> bool:
    """Equal value for value and type for type (NaN equals NaN, -0.0 is not 0.0), with
    the keys of every dict in the same order."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float):
        return (math.isnan(a) and math.isnan(b)) or (
            a == b and math.copysign(1, a) == math.copysign(1, b)
        )
    return bool(a == b)


def _rows() -> list[dict[str, Any]]:
    ok = {
        "run": 0,
        "controller.kp": 100.0,
        "task.target.pos": [0.55, 1.21],
        "status": "ok",
        "reach.reached": True,
        "reach.time_to_target": float("nan"),
        "reach.final_tip_error": -0.0,
        "reach.peak": float("inf"),
        "final.q1": 0.1,
    }
    return [
        ok,
        {**ok, "run": 1, "controller.kp": 2.5e-300, "reach.reached": False},
        # A failed run has fewer columns; a value of another type makes a column JSON.
        {"run": 2, "controller.kp": 3, "task.target.pos": [1, 2.0], "status": "error: x"},
        {**ok, "run": 3, "reach.time_to_target": None, "task.target.pos": [0.5, 1.0, 2.0]},
        {"run": 2**70, "controller.kp": [[1.0], [2.0]], "status": "ok", "extra": {"a": 1}},
    ]


def test_rows_read_back_as_written_key_order_and_types_included() -> None:
    rows = _rows()
    assert _same(decode_rows(encode_rows(rows), "p"), rows)
    # The columns of plain floats are stored raw, not as digits.
    header = encode_rows(rows[:2])
    assert b"0.1" not in header and b"2.5e-300" not in header


scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.booleans(),
    st.none(),
    st.text(max_size=5),
)
values = st.one_of(
    scalars, st.lists(st.floats(allow_nan=True), max_size=3), st.lists(scalars, max_size=3)
)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.dictionaries(st.sampled_from(["a", "b", "c", "d"]), values, min_size=1),
        min_size=1,
        max_size=6,
    )
)
def test_any_rows_of_plain_values_read_back_as_written(rows: list[dict[str, Any]]) -> None:
    assert _same(decode_rows(encode_rows(rows), "p"), rows)


@pytest.mark.parametrize(
    "damage",
    [
        lambda data: data[:-3],  # a value cut short
        lambda data: b"{" + data,  # not a chunk
        lambda data: data.replace(b'"version": 2', b'"version": 9'),
        lambda data: data.replace(b'"count": 2', b'"count": 3'),  # a row missing
    ],
)
def test_a_damaged_chunk_is_refused_naming_it(damage: Any) -> None:
    data = encode_rows(_rows()[:2])
    with pytest.raises(ConfigError, match="cannot read this chunk") as caught:
        decode_rows(damage(data), "out.parts/part-000000-x.rows")
    assert caught.value.source == "out.parts/part-000000-x.rows"


def test_resume_reads_json_chunks_of_earlier_versions_and_chunks_of_this_one(
    plugins: Registry, base: dict[str, Any], tmp_path: Path
) -> None:
    study = study_from_config(
        {"scenario": base, "grid": {"controller.kp": [100.0, 200.0, 300.0]}}, source="s.toml"
    )
    output = tmp_path / "r.parquet"
    fresh = run_study(study, chunk_size=1)
    rows = fresh.to_dict("records")
    store = ResultStore(study, output)
    store.start(resume=False)
    # Run 0 as an earlier version wrote it, run 1 as this one does; run 2 is missing.
    (store.parts / "part-000000-old.json").write_text(json.dumps({"rows": [rows[0]]}))
    store.add([rows[1]])
    assert sorted(p.suffix for p in store.parts.glob("part-*")) == [".json", CHUNK_SUFFIX]
    done = ResultStore(study, output).start(resume=True)
    assert sorted(done) == [0, 1]
    assert _same(done[1], rows[1])
    resumed = run_study(study, output=output, resume=True)
    assert resumed.equals(fresh)


@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("part-000000-old.json", '{"rows": [{"run": 0, '),  # an earlier version's, cut short
        ("part-000000-old.json", '{"rows": [{"status": "ok"}]}'),  # a row with no run
        ("part-000000-new.rows", "not a chunk"),
    ],
)
def test_a_resume_refuses_a_damaged_chunk_by_name_and_deleting_it_redoes_its_rows(
    plugins: Registry, base: dict[str, Any], tmp_path: Path, name: str, text: str
) -> None:
    study = study_from_config(
        {"scenario": base, "grid": {"controller.kp": [100.0, 200.0]}}, source="s.toml"
    )
    output = tmp_path / "r.parquet"
    fresh = run_study(study, chunk_size=1)
    store = ResultStore(study, output)
    store.start(resume=False)
    store.add([fresh.to_dict("records")[1]])
    damaged = store.parts / name
    damaged.write_text(text)
    with pytest.raises(ConfigError, match="delete it to run its rows again") as caught:
        run_study(study, output=output, resume=True)
    assert caught.value.source == str(damaged)
    damaged.unlink()  # as the message says
    assert run_study(study, output=output, resume=True).equals(fresh)


def test_a_chunk_damaged_after_it_was_written_is_refused() -> None:
    # A flipped bit in a raw float still parses: the digest at the end catches it.
    data = bytearray(encode_rows(_rows()[:2]))
    raw = data.index(struct.pack("<d", 0.1))
    data[raw] ^= 0x01
    with pytest.raises(ConfigError, match="SHA-256 does not match"):
        decode_rows(bytes(data), "out.parts/part-000000-x.rows")


def test_a_chunk_of_the_previous_format_without_a_digest_is_read() -> None:
    rows = _rows()[:2]
    data = encode_rows(rows)[: -hashlib.sha256().digest_size]
    old = data.replace(b'"version": 2', b'"version": 1')
    assert _same(decode_rows(old, "p"), rows)


def test_a_chunk_holding_runs_the_study_does_not_have_is_refused(
    plugins: Registry, base: dict[str, Any], tmp_path: Path
) -> None:
    study = study_from_config(
        {"scenario": base, "grid": {"controller.kp": [100.0, 200.0]}}, source="s.toml"
    )
    output = tmp_path / "r.parquet"
    store = ResultStore(study, output)
    store.start(resume=False)
    store.add([{"run": 7, "status": "ok"}])
    with pytest.raises(ConfigError, match="it holds run 7, not in this study"):
        ResultStore(study, output).start(resume=True)


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_read_table_gives_back_the_table_run_study_returned(
    plugins: Registry, base: dict[str, Any], tmp_path: Path, suffix: str
) -> None:
    study = study_from_config(
        {
            "scenario": base,
            "grid": {
                "controller.type": ["joint_pd", "computed_torque"],
                "task.target.pos": [[0.55, 1.21], [0.5, 1.0]],
            },
        },
        source="s.toml",
    )
    output = tmp_path / f"r{suffix}"
    table = run_study(study, output=output)
    again = read_table(output)
    assert again["task.target.pos"].tolist() == [[0.55, 1.21], [0.5, 1.0]] * 2
    assert again["controller.type"].tolist() == table["controller.type"].tolist()
    pd.testing.assert_frame_equal(again, table, check_dtype=False)
    # Whole tables as values: a varied list of [[skeleton.link]] tables, arrays inside.
    links = base["skeleton"]["link"]
    longer = [{**links[0], "length": 1.1}, links[1]]
    study = study_from_config(
        {"scenario": base, "grid": {"skeleton.link": [links, longer]}}, source="s.toml"
    )
    table = run_study(study, output=output)
    again = read_table(output)
    assert again["skeleton.link"].tolist() == [links, longer]
    pd.testing.assert_frame_equal(again, table, check_dtype=False)


def test_a_background_store_writes_every_chunk_handed_to_it_and_raises_a_failed_write(
    plugins: Registry, base: dict[str, Any], tmp_path: Path
) -> None:
    study = study_from_config(
        {"scenario": base, "grid": {"controller.kp": [100.0, 200.0, 300.0]}}, source="s.toml"
    )
    rows = run_study(study, chunk_size=1).to_dict("records")
    output = tmp_path / "r.parquet"
    store = ResultStore(study, output, background=True)
    store.start(resume=False)
    for row in rows:
        store.add([row])
    store.wait()  # every chunk on disk: a resume finds them all
    done = ResultStore(study, output).start(resume=True)
    assert sorted(done) == [0, 1, 2] and all(_same(done[r["run"]], r) for r in rows)
    # A chunk that cannot be written (its folder is a file now): the next wait raises it.
    for part in store.parts.iterdir():
        part.unlink()
    store.parts.rmdir()
    store.parts.write_text("not a folder")
    store.add([rows[0]])
    with pytest.raises(OSError):
        store.wait()


def test_a_study_interrupted_between_chunks_keeps_every_chunk_finished_before(
    plugins: Registry, base: dict[str, Any], tmp_path: Path
) -> None:
    study = study_from_config(
        {"scenario": base, "grid": {"controller.kp": [100.0, 200.0, 300.0]}}, source="s.toml"
    )
    output = tmp_path / "r.parquet"

    def interrupt(done: int, total: int) -> None:
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_study(study, output=output, chunk_size=1, progress=interrupt)
    # The chunks handed to the store's writer were written before run_study returned.
    assert sorted(ResultStore(study, output).start(resume=True)) == [0, 1]
    resumed = run_study(study, output=output, resume=True)
    assert resumed.equals(run_study(study))
