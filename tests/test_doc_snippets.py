"""Every fenced shell and Python block of the docs runs as written.

Collects README.md, docs/**/*.md, every distribution's README and the plugin
example's README, and runs each file's blocks in order (`tests/snippets.py` says how
a command line runs) in a scratch directory holding copies of ``examples/`` and
``tools/``: the shell blocks of one page share that directory, as a reader's shell
does, and its Python blocks share one namespace. A ``console`` block's output lines
must be what its command prints (``…`` marks lines left out). A block that is deliberately not
runnable is preceded by ``<!-- not-run: reason -->``; there are few, and every one
must give a reason. Two runner processes share the files (each keeps the compiled
kernels warm across its files, and takes the next file the other has not taken).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import uuid
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[1]
RUNNER = REPO / "tests" / "snippets.py"
sys.path.insert(0, str(RUNNER.parent))
import snippets  # noqa: E402

DOCS = sorted(
    {
        REPO / "README.md",
        *REPO.glob("docs/**/*.md"),
        *REPO.glob("packages/*/README.md"),
        *REPO.glob("plugins/*/README.md"),
        REPO / "examples" / "plugin-example" / "README.md",
    }
)
MAX_NOT_RUN = 14  # servers, installs, the Qt loop, the mutation run: each says why


def _name(doc: Path) -> str:
    return doc.relative_to(REPO).as_posix()


def _runnable(doc: Path) -> bool:
    return any(
        lang in ("python", "console", *snippets.SHELL_LANGUAGES) and reason is None
        for _, lang, _, reason in snippets.blocks(doc.read_text(encoding="utf-8"))
    )


def _workdir(root: Path, doc: Path) -> Path:
    work = root / _name(doc).replace("/", "__")
    if doc.parent.name == "plugin-example":  # its README runs from the package itself
        shutil.copytree(doc.parent, work, ignore=shutil.ignore_patterns("__pycache__"))
        return work
    shutil.copytree(
        REPO / "examples",
        work / "examples",
        ignore=shutil.ignore_patterns("plugin-example", "__pycache__", "*.pyc"),
    )
    shutil.copytree(REPO / "tools", work / "tools", ignore=shutil.ignore_patterns("__pycache__"))
    return work


WORKERS = 2  # processes; each runs the next file not yet taken, one after the other


def _cost(doc: Path) -> float:
    """A rough guess of a file's running time: its text, and seconds per window."""
    text = doc.read_text(encoding="utf-8")
    windows = 0
    for _, lang, body, reason in snippets.blocks(text):
        if lang in (*snippets.SHELL_LANGUAGES, "console") and reason is None:
            windows += sum(
                snippets._window_words(command, REPO) is not None
                for command in snippets.command_lines(lang, body)
            )
    return len(text) / 1000 + windows * snippets.GUI_SECONDS / snippets.WINDOWS_AT_ONCE


@pytest.fixture(scope="module")
def results(
    tmp_path_factory: pytest.TempPathFactory, command_pool: Executor
) -> dict[str, str | None]:
    """{doc: None when every block ran, else what failed}, for every runnable doc."""
    root = tmp_path_factory.mktemp("snippets")
    docs = [doc for doc in DOCS if _runnable(doc)]
    # The costliest first: each worker takes the next file not yet taken (a claim file
    # in `claims`), so the workers finish at about the same time.
    docs.sort(key=lambda doc: -_cost(doc))
    claims = root / "claims"
    claims.mkdir()
    pairs = [str(part) for doc in docs for part in (doc, _workdir(root, doc))]

    def run(index: int) -> tuple[dict[str, str | None], str]:
        report = root / f"report{index}.json"
        argv = [sys.executable, str(RUNNER), str(report), "--claims", str(claims), *pairs]
        done = subprocess.run(argv, capture_output=True, text=True, timeout=3600, check=False)
        if not report.exists():
            return {}, f"runner {index} died:\n{done.stderr[-4000:]}"
        found: dict[str, str | None] = json.loads(report.read_text(encoding="utf-8"))
        return found, ""

    futures = [command_pool.submit(run, i) for i in range(WORKERS)]
    merged: dict[str, str | None] = {}
    deaths = []
    for future in futures:
        found, death = future.result()
        merged.update(found)
        deaths += [death] if death else []
    # A file no report names was taken by a runner that died before it wrote one.
    for doc in docs:
        merged.setdefault(str(doc), "\n".join(deaths) or "no runner reported it")
    return merged


@pytest.mark.parametrize("doc", DOCS, ids=_name)
def test_every_block_of_the_doc_runs(doc: Path, results: dict[str, str | None]) -> None:
    if not _runnable(doc):
        pytest.skip(f"{_name(doc)} has no runnable block")
    failure = results[str(doc)]
    assert failure is None, failure


def test_not_run_blocks_are_few_and_give_a_reason() -> None:
    marked = []
    for doc in DOCS:
        text = doc.read_text(encoding="utf-8")
        marked += [f"{_name(doc)}:{line}" for line, _, _, reason in snippets.blocks(text) if reason]
        assert text.count("not-run:") == sum(1 for *_, r in snippets.blocks(text) if r), (
            f"{_name(doc)}: a not-run marker that is not right before a block"
        )
    assert len(marked) <= MAX_NOT_RUN, marked


PRINTED = """scenario    examples/reach.toml
frames      1001 (1000 steps of 2 ms)
wall time   0.069 s (29.1× real time)
metrics
  reach.final_tip_error                     3.43871e-05
  reach.tolerance                           0.02
  reach.reached                             true
"""


@pytest.mark.parametrize(
    ("shown", "matches"),
    [
        (PRINTED.splitlines(), True),
        (["scenario    examples/reach.toml", "frames      1001 (1000 steps of 2 ms)"], True),
        (["scenario    examples/reach.toml", "…", "  reach.reached                             true"], True),
        (["…", "  reach.tolerance                           0.02"], True),
        # A wall time differs run to run: only its label is compared.
        (["scenario    examples/reach.toml", "frames      1001 (1000 steps of 2 ms)",
          "wall time   0.539 s (3.7× real time)"], True),
        # A stale value, a line left out without a "…", output before the first line shown.
        (["scenario    examples/reach.toml", "frames      1001 (1000 steps of 1 ms)"], False),
        (["metrics", "  reach.final_tip_error                     3.43871e-05",
          "  reach.reached                             true"], False),
        (["…", "metrics", "  reach.final_tip_error                     3.43871e-05",
          "  reach.reached                             true"], False),
        (["frames      1001 (1000 steps of 2 ms)"], False),
        (["…", "  reach.peak_tip_speed                      0.276568"], False),
        (["scenario    examples/reach.toml", "frames      1001 (1000 steps of 2 ms)",
          "wall clock  0.069 s"], False),
    ],
)  # fmt: skip
def test_console_output_is_compared_with_what_the_command_printed(
    shown: list[str], matches: bool
) -> None:
    assert snippets.output_matches(shown, PRINTED) is matches


def test_each_console_command_gets_the_lines_under_it() -> None:
    body = "$ skelarm a\none\n…\n$ skelarm b\n$ skelarm c\ntwo\n"
    assert snippets.console_outputs(body) == [["one", "…"], [], ["two"]]
    assert list(snippets.command_lines("console", body)) == ["skelarm a", "skelarm b", "skelarm c"]


def _toml_blocks() -> list[tuple[str, str]]:
    found = []
    for doc in DOCS:
        for line, lang, body, reason in snippets.blocks(doc.read_text(encoding="utf-8")):
            if lang == "toml" and reason is None:
                found.append((f"{_name(doc)}:{line}", body))
    return found


@pytest.mark.parametrize(("where", "body"), _toml_blocks(), ids=[w for w, _ in _toml_blocks()])
def test_every_toml_block_is_valid_toml_and_a_whole_scenario_loads(
    where: str, body: str, skelarm_registry: Any
) -> None:
    # A reader copies these into files; an include (`--8<--`) is checked where it
    # lives, and a block showing elided values ("...", "…") is an outline, not a file.
    import tomllib

    from skelarm.scenario import scenario_from_config

    if body.lstrip().startswith("--8<--") or "..." in body or "…" in body:
        pytest.skip("an include or an outline")
    data = tomllib.loads(body)
    if {"skeleton", "task", "controller"} <= set(data):  # a whole scenario file
        skelarm_registry("tasks_reaching", "tasks_tracking", "ctrl_classic", "ctrl_reaching")
        scenario_from_config(data, source=where, base_dir=REPO)


def test_windows_run_side_by_side_and_each_still_counts(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Stand-ins for window commands (a `tools/` script without --save): one that stays
    # open, one that dies early. The staying one is stopped once it has had its time,
    # the early death fails its document, naming the block and the exit code.
    monkeypatch.setattr(snippets, "GUI_SECONDS", 1.0)
    monkeypatch.chdir(tmp_path)  # run_document changes directory
    tools = tmp_path / "tools"
    tools.mkdir()
    (tools / "stay.py").write_text(
        "import pathlib, os, time\n"
        "pathlib.Path(f'pid{os.getpid()}').write_text('')\n"
        "time.sleep(60)\n"
    )
    (tools / "die.py").write_text("import sys, time\ntime.sleep(0.2)\nsys.exit(3)\n")
    doc = tmp_path / "doc.md"
    doc.write_text("```sh\npython tools/stay.py\npython tools/stay.py\necho next\n```\n")
    report = snippets.run_document(doc, tmp_path)
    assert report == [
        "doc.md:1: `echo next` ok",
        "doc.md:1: `python tools/stay.py` ok",
        "doc.md:1: `python tools/stay.py` ok",
    ]
    pids = [int(p.name[3:]) for p in tmp_path.glob("pid*")]
    assert len(pids) == 2  # both ran, side by side with the block's last command
    for pid in pids:  # and neither outlives its document
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    doc.write_text("```sh\npython tools/stay.py\n```\n\n```sh\npython tools/die.py\n```\n")
    with pytest.raises(snippets.SnippetError, match=r"doc.md:5: `python tools/die.py` exited 3"):
        snippets.run_document(doc, tmp_path)


def test_a_python_block_runs_from_one_file_across_runs_so_numba_caches_it(
    tmp_path: Path,
) -> None:
    # Each run gets a new scratch directory; the block's source file must not be in
    # it, or an ``njit(cache=True)`` block compiles afresh every run (the MPC README's
    # loop: ~30 s), and what numba cached must load in the next runner process. A
    # changed block is a new file, and the old one goes.
    doc = tmp_path / "cached_block.md"
    block = (
        "import pathlib\n\nimport numba\n\n\n@numba.njit(cache=True)\n"
        f"def twice(x):\n    return 2 * x  # {uuid.uuid4().hex}\n\n\ntwice(1.5)\n"
        "hits, misses = twice.stats.cache_hits, twice.stats.cache_misses\n"
        "pathlib.Path('stats').write_text(f'{sum(hits.values())} {sum(misses.values())}')\n"
    )

    def run(text: str, workdir: Path) -> str:
        doc.write_text(f"```python\n{text}```\n", encoding="utf-8")
        workdir.mkdir()
        argv = [sys.executable, str(RUNNER), str(tmp_path / "report.json"), str(doc), str(workdir)]
        subprocess.run(argv, capture_output=True, check=True, timeout=600)
        report = json.loads((tmp_path / "report.json").read_text(encoding="utf-8"))
        assert report == {str(doc): None}, report
        return (workdir / "stats").read_text(encoding="utf-8")

    # (cache hits, misses): compiled once, then loaded by the next runner.
    assert [run(block, tmp_path / "first"), run(block, tmp_path / "second")] == ["0 1", "1 0"]
    (source,) = snippets.SOURCES.glob("cached_block_line1_*.py")
    assert source.read_text(encoding="utf-8") == block
    run(block.replace("2 * x", "3 * x"), tmp_path / "third")
    (changed,) = snippets.SOURCES.glob("cached_block_line1_*.py")
    assert changed != source and "3 * x" in changed.read_text(encoding="utf-8")
