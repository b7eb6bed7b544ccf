"""Every fenced shell and Python block of the docs runs as written.

Collects README.md, docs/**/*.md, every distribution's README and the plugin
example's README, and runs each file's blocks in order (`tests/snippets.py` says how
a command line runs) in a scratch directory holding copies of ``examples/`` and
``tools/``: the shell blocks of one page share that directory, as a reader's shell
does, and its Python blocks share one namespace. A ``console`` block's output lines
must be what its command prints (``…`` marks lines left out). A block that is deliberately not
runnable is preceded by ``<!-- not-run: reason -->``; there are few, and every one
must give a reason. Two runner processes share the files (each keeps the compiled
kernels warm across its files).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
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


WORKERS = 2  # processes; each runs its share of the files one after the other


@pytest.fixture(scope="module")
def results(
    tmp_path_factory: pytest.TempPathFactory, command_pool: Executor
) -> dict[str, str | None]:
    """{doc: None when every block ran, else what failed}, for every runnable doc."""
    root = tmp_path_factory.mktemp("snippets")
    docs = [doc for doc in DOCS if _runnable(doc)]
    # Largest first, dealt round-robin: the workers finish at about the same time.
    docs.sort(key=lambda doc: -len(doc.read_text(encoding="utf-8")))
    shares = [docs[i::WORKERS] for i in range(WORKERS)]

    def run(index: int, share: list[Path]) -> dict[str, str | None]:
        report = root / f"report{index}.json"
        argv = [sys.executable, str(RUNNER), str(report)]
        for doc in share:
            argv += [str(doc), str(_workdir(root, doc))]
        done = subprocess.run(argv, capture_output=True, text=True, timeout=3600, check=False)
        if not report.exists():
            return {str(doc): f"the runner died:\n{done.stderr[-4000:]}" for doc in share}
        found: dict[str, str | None] = json.loads(report.read_text(encoding="utf-8"))
        return found

    futures = [command_pool.submit(run, i, share) for i, share in enumerate(shares) if share]
    merged: dict[str, str | None] = {}
    for future in futures:
        merged.update(future.result())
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
