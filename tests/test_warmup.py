"""The background warm-up (`tests/warmup.py`, started by the root ``conftest.py``)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

REPO = Path(__file__).resolve().parents[1]


def _warmup() -> ModuleType:
    spec = importlib.util.spec_from_file_location("skelarm_warmup", REPO / "tests" / "warmup.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_the_warm_up_runs_shipped_mpc_examples() -> None:
    # It discards its output: a renamed example would make it fail unseen, and the
    # suite would silently compile cold again.
    warmup = _warmup()
    for scenario, controller in warmup.CASES:
        assert (warmup.EXAMPLES / scenario).is_file()
        override = warmup.EXAMPLES / "controllers" / controller
        assert 'type = "mpc"' in override.read_text(encoding="utf-8")


def test_the_warm_up_compiles_a_cached_block_of_each_of_its_docs() -> None:
    # Likewise: a doc whose compiled block lost its cache=True (or moved) would leave
    # the warm-up compiling nothing, and the doc test compiling it cold.
    warmup = _warmup()
    sys.path.insert(0, str(REPO / "tests"))
    import snippets

    for doc in warmup.COMPILED_DOCS:
        bodies = [
            body
            for _, language, body, reason in snippets.blocks(doc.read_text(encoding="utf-8"))
            if language == "python" and reason is None
        ]
        assert any("@numba.njit(cache=True)" in body for body in bodies), doc


def test_each_test_the_warm_up_runs_ahead_exists() -> None:
    # A renamed or moved test would be run ahead as "no tests ran", unseen, and the
    # suite would compile its kernels cold again.
    import ast

    for test in _warmup().PREFETCH:
        path, _, name = test.partition("::")
        tree = ast.parse((REPO / path).read_text(encoding="utf-8"))
        defined = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
        assert name.partition("[")[0] in defined if name else defined, test
