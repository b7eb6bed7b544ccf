"""The docs site covers the code: every public name, every module, every page in the nav.

`mkdocs build --strict` (in .ci/run) checks links, includes and that every API
reference resolves; these tests check that nothing is left out of it.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import yaml

import skelarm

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
PROSE = [p for p in DOCS.rglob("*.md") if "reference" not in p.parts]


def _nav_pages(node: object) -> list[str]:
    if isinstance(node, str):
        return [node]
    if isinstance(node, list):
        return [page for item in node for page in _nav_pages(item)]
    if isinstance(node, dict):
        return [page for value in node.values() for page in _nav_pages(value)]
    return []


def _config() -> dict[str, object]:
    class Loader(yaml.SafeLoader):
        pass

    # mkdocs.yml may use !!python/name tags (e.g. for a slugify function): read past them.
    Loader.add_multi_constructor("tag:yaml.org,2002:python/", lambda *_: None)
    return dict(yaml.load((REPO / "mkdocs.yml").read_text(encoding="utf-8"), Loader=Loader))


def test_every_page_is_in_the_nav_and_every_nav_entry_exists() -> None:
    nav = _nav_pages(_config()["nav"])
    pages = sorted(p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md"))
    assert sorted(nav) == pages


def test_every_public_kernel_name_is_described_in_the_prose_docs() -> None:
    text = "\n".join(p.read_text(encoding="utf-8") for p in PROSE)
    public = [n for n in skelarm.__all__ if not n.startswith("_") and n != "kernels"]
    missing = [n for n in public if not re.search(rf"\b{re.escape(n)}\b", text)]
    assert not missing, f"public names no docs page mentions: {missing}"


def test_the_api_reference_covers_every_kernel_module_and_every_plugin() -> None:
    text = "\n".join(p.read_text(encoding="utf-8") for p in (DOCS / "reference").glob("*.md"))
    referenced = set(re.findall(r"^::: ([\w.]+)", text, re.MULTILINE))
    kernel = REPO / "packages" / "skelarm" / "src" / "skelarm"
    modules = {f"skelarm.{p.stem}" for p in kernel.glob("*.py") if p.stem != "__init__"}
    modules -= {"skelarm.__main__"}
    modules |= {"skelarm.examples"}
    packages = {p.name for p in (REPO / "plugins").glob("*/src/*") if (p / "__init__.py").exists()}
    missing = sorted((modules | packages | {"skelarm"}) - referenced)
    assert not missing, f"no API reference for {missing}"


def test_every_snippet_include_is_intact_and_names_a_file() -> None:
    # A formatter that rewrites `--8<-- "path"` leaves text mkdocs no longer includes.
    for page in DOCS.rglob("*.md"):
        for line in page.read_text(encoding="utf-8").splitlines():
            if "8<" in line or "8 <" in line:
                match = re.fullmatch(r'--8<-- "([^"]+)"', line)
                assert match, f"{page.name}: not a snippet include: {line!r}"
                assert (REPO / match.group(1)).is_file(), f"{page.name}: no file {match.group(1)}"


def test_the_home_page_leads_to_every_page_and_names_every_distribution() -> None:
    # A newcomer starts at index.md: a page it does not link, or a distribution its
    # table leaves out, is one they never find (studies and reliability were missing).
    text = (DOCS / "index.md").read_text(encoding="utf-8")
    start = text.split("## Where to start")[1].split("\n## ")[0]
    linked = set(re.findall(r"\]\(([\w/.-]+\.md)\)", start))
    nav = set(_nav_pages(_config()["nav"])) - {"index.md"}
    assert sorted(nav - linked) == []
    table = text.split("## The distributions")[1].split("\n## ")[0]
    listed = set(re.findall(r"^\| `([\w-]+)` \|", table, re.MULTILINE))
    projects = [*REPO.glob("packages/*/pyproject.toml"), *REPO.glob("plugins/*/pyproject.toml")]
    names = {
        re.findall(r'^name = "([\w-]+)"', p.read_text(encoding="utf-8"), re.M)[0] for p in projects
    }
    assert len(names) == len(projects) >= 9
    assert sorted(names - listed) == []


def test_every_public_kernel_function_class_and_method_has_a_docstring() -> None:
    # What mkdocstrings renders on the API reference: an undocumented public name shows
    # up there as a bare signature.
    missing = []
    modules = [m.name for m in pkgutil.iter_modules(skelarm.__path__) if m.name[0] != "_"]
    for name in ["skelarm", *(f"skelarm.{m}" for m in modules)]:
        module = importlib.import_module(name)
        for public in getattr(module, "__all__", []):
            obj = getattr(module, public)
            function = getattr(obj, "py_func", obj)  # a kernel: its Python function
            if not (inspect.isfunction(function) or inspect.isclass(function)):
                continue
            if not (function.__doc__ or "").strip():
                missing.append(f"{name}.{public}")
            for attribute, value in vars(obj).items() if inspect.isclass(obj) else []:
                method = value.fget if isinstance(value, property) else value
                method = getattr(method, "__func__", method)
                if attribute[0] != "_" and inspect.isfunction(method) and not method.__doc__:
                    missing.append(f"{name}.{public}.{attribute}")
    assert sorted(set(missing)) == []
