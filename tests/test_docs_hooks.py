"""Every hook is documented: a docstring with an example, and a section in docs/plugins.md."""

from pathlib import Path

import pytest

from skelarm import hookspecs

DOCS = Path(__file__).resolve().parents[1] / "docs" / "plugins.md"


@pytest.mark.parametrize("name", hookspecs.HOOK_NAMES)
def test_hook_has_docstring_with_example(name: str) -> None:
    doc = getattr(hookspecs, name).__doc__ or ""
    assert "Example::" in doc and "@skelarm.hookimpl" in doc


@pytest.mark.parametrize("name", hookspecs.HOOK_NAMES)
def test_hook_has_a_section_in_the_plugin_guide(name: str) -> None:
    assert f"### `{name}`" in DOCS.read_text(encoding="utf-8")


def test_hook_names_list_every_hookspec() -> None:
    declared = {n for n in dir(hookspecs) if n.startswith("skelarm_")}
    assert declared == set(hookspecs.HOOK_NAMES)
