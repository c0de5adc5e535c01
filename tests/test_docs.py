"""The documentation site's sources, checked without running Sphinx (the real check is the
``sphinx-build -W`` of ``.ci/run``): every page is reachable from a toctree and every toctree
entry exists, and the API reference's list of public modules and names
(``docs/_ext/public_names.py``) is what the source files say, read with :mod:`ast` instead of
importing them.
"""

from __future__ import annotations

import ast
import dataclasses
import fnmatch
import re
import sys
import types
import typing
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
PACKAGES = ["cosim", "analysis", "fmus"]
# written at build time: the API pages and the notebooks' copies (docs/conf.py)
GENERATED = ("api/generated/", "notebooks/")

sys.path.insert(0, str(DOCS / "_ext"))
from public_names import module_api, own_doc, public_module_names  # noqa: E402

TOCTREE = re.compile(r"^```\{toctree\}\n(.*?)^```", re.MULTILINE | re.DOTALL)


def _pages() -> set[str]:
    """The Markdown pages of the site by document name (``docs/README.md`` is GitHub's)."""
    return {p.relative_to(DOCS).with_suffix("").as_posix() for p in DOCS.rglob("*.md")
            if not p.relative_to(DOCS).as_posix().startswith(("_build/", "README.md",
                                                             *GENERATED))}


def _toctrees() -> list[tuple[str, str, bool]]:
    """(the page holding it, entry as a document name, glob) for every toctree entry."""
    found = []
    for page in _pages():
        text = (DOCS / f"{page}.md").read_text()
        folder = page.rpartition("/")[0]
        for body in TOCTREE.findall(text):
            glob = ":glob:" in body
            for line in body.splitlines():
                entry = line.strip()
                if entry and not entry.startswith(":"):
                    found.append((page, f"{folder}/{entry}".lstrip("/"), glob))
    return found


def test_every_page_is_in_a_toctree_and_every_entry_exists():
    pages = _pages()
    notebooks = {f"notebooks/{p.stem}" for p in (ROOT / "notebooks").glob("*.ipynb")}
    entries = _toctrees()
    named = set()
    for page, entry, glob in entries:
        if entry.startswith("api/generated/"):
            continue  # checked against the packages below
        matches = {d for d in pages | notebooks
                   if (fnmatch.fnmatch(d, entry) if glob else d == entry)}
        assert matches, f"docs/{page}.md: toctree entry {entry!r} names no page"
        named |= matches
    assert pages - named == {"index"}, f"pages in no toctree: {sorted(pages - named - {'index'})}"
    assert notebooks <= named
    api = {e.removeprefix("api/generated/") for _, e, _ in entries if "api/generated/" in e}
    assert api == set(PACKAGES)


def _source_modules() -> dict[str, Path]:
    """Every public module by its dotted name, from the file system."""
    modules = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            if not any(part.startswith("_") for part in parts):
                modules[".".join(parts)] = path
    return modules


# what a type alias or an alias of a class is (typing's Callable[...] and Optional[...] too)
ALIAS_TYPES = (type, types.GenericAlias, types.UnionType, type(typing.Callable[[], None]))
CONSTANT = re.compile(r"^([A-Z][A-Z0-9_]*)\s*(?::[^=]*)?=(?!=)", re.MULTILINE)


def _source_public_names(path: Path) -> set[str]:
    """``__all__`` where the file assigns one, else its top-level classes and functions and
    the UPPER_CASE names assigned at the start of a line."""
    text = path.read_text()
    tree = ast.parse(text)
    for node in tree.body:
        if (isinstance(node, ast.Assign)
                and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets)):
            return set(ast.literal_eval(node.value))
    return {node.name for node in tree.body
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))
            and not node.name.startswith("_")} | set(CONSTANT.findall(text))


@pytest.mark.slow
def test_the_api_reference_lists_every_public_module_and_name():
    sources = _source_modules()
    listed = public_module_names(PACKAGES)
    assert sorted(sources) == listed
    for name in listed:
        api = module_api(name, set(listed))
        documented = set(api.defined) | set(api.reexported)
        expected = _source_public_names(sources[name]) - {
            s.rpartition(".")[2] for s in api.submodules}
        # type aliases (Vector3 = tuple[...]) and aliases of classes are documented too
        aliases = {n for n in documented - expected
                   if isinstance(getattr(api.module, n), ALIAS_TYPES)}
        assert documented - aliases == expected, (name, (documented - aliases) ^ expected)


class _Base:
    """Documented."""

    def step(self):
        """What a step does."""


class _Child(_Base):
    def step(self):  # an override shows its base's docstring: documented
        pass


@dataclasses.dataclass
class _Plain:
    a: int = 0


@dataclasses.dataclass
class _Told:
    """Documented."""

    a: int = 0


class _Refused(ValueError):
    pass


def test_a_class_without_its_own_docstring_counts_as_undocumented():
    """The build's check reads a class's own docstring: not its base's (``inspect.getdoc``
    inherits it) and not the signature ``dataclass`` writes where there is none; a method
    that overrides a documented one is documented."""
    assert [bool(own_doc(c)) for c in (_Base, _Child, _Plain, _Told, _Refused)] == [
        True, False, False, True, False]
    assert own_doc(_Child.step) == "What a step does."
