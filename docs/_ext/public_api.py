"""The API reference's pages, generated from the packages themselves, and the check that every
public name is documented (what is public: :mod:`public_names`, also stated on the reference's
index page).

At ``builder-inited`` one reStructuredText page per public module of ``public_api_packages`` is
written into ``docs/api/generated/`` (gitignored): the module's docstring, a toctree of its
public submodules, a list of what it re-exports (linked to where each name is documented) and
an autodoc entry for each name defined there. At ``env-check-consistency`` every public module,
class, function, method and property must have a docstring (``inspect.getdoc``, so a method
that overrides a documented one inherits its docstring, as autodoc shows it) and must have
been documented by autodoc: each one missing is a warning naming it, an error under ``-W``.
"""

from __future__ import annotations

import ast
import functools
import importlib
import inspect
import re
from pathlib import Path

from public_names import (
    ModuleApi,
    expected_names,
    is_alias,
    is_class,
    is_function,
    module_api,
    own_doc,
    public_module_names,
)
from sphinx.application import Sphinx
from sphinx.pycode import ModuleAnalyzer
from sphinx.util import logging

logger = logging.getLogger(__name__)

OUT_DIR = "api/generated"


def _role(obj: object) -> str:
    if is_class(obj):
        return "exc" if issubclass(obj, BaseException) else "class"
    return "func" if is_function(obj) else "data"


def module_page(api: ModuleApi) -> str:
    """The reStructuredText of one module's page."""
    title = f"``{api.name}``"
    lines = [title, "=" * len(title), "", f".. automodule:: {api.name}", ""]
    if api.submodules:
        lines += [".. rubric:: Modules", "", ".. toctree::", "   :maxdepth: 1", ""]
        lines += [f"   {sub}" for sub in api.submodules] + [""]
    if api.reexported:
        lines += [".. rubric:: Re-exported here", "",
                  "Importable from this module, documented where they are defined:", ""]
        for attr, canonical in sorted(api.reexported.items()):
            role = _role(importlib.import_module(canonical.rpartition(".")[0])
                         .__dict__[canonical.rpartition(".")[2]])
            role = "class" if role == "exc" else role
            lines.append(f"- :py:{role}:`{attr} <{canonical}>`")
        lines.append("")
    for attr, obj in api.defined.items():
        target = f"{api.name}.{attr}"
        if is_class(obj):
            kind = "autoexception" if issubclass(obj, BaseException) else "autoclass"
            lines += [f".. {kind}:: {target}", "   :members:", "   :show-inheritance:", ""]
        elif is_function(obj):
            lines += [f".. autofunction:: {target}", ""]
        else:  # data by hand: autodoc shows a str's docstring for an undocumented str
            lines += [f".. py:data:: {attr}", f"   :module: {api.name}", "",
                      *_data_doc(api.name, attr, obj), ""]
    return "\n".join(lines)


def _plain(obj: object) -> bool:
    """A number, a string or a tuple of them: a value worth showing (not a path of the
    machine that built the site, not an object's repr)."""
    if isinstance(obj, tuple):
        return all(_plain(item) for item in obj)
    return isinstance(obj, (bool, int, float, str))


def _data_doc(module: str, attr: str, obj: object) -> list[str]:
    """A module constant's ``#:`` comment or docstring, and its value when short or an alias
    (a table's value can be pages long: its comment says what it holds)."""
    comments = ModuleAnalyzer.for_module(module).find_attr_docs().get(("", attr), [])
    text = list(comments)
    value = repr(obj)
    if is_alias(obj):
        text += ["", f"Alias of ``{value}``."]
    elif _plain(obj) and len(value) <= 80:
        text += ["", f"Value: ``{value}``"]
    return [f"   {line}" if line else "" for line in text]


def _write_if_changed(path: Path, text: str) -> None:
    # an unchanged page keeps its mtime, so Sphinx does not re-read it
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)


def generate(app: Sphinx) -> None:
    """Write a page per public module into ``api/generated`` and remember what is public."""
    packages = app.config.public_api_packages
    names = public_module_names(packages)
    all_modules = set(names)
    out = Path(app.srcdir) / OUT_DIR
    out.mkdir(parents=True, exist_ok=True)
    apis = [module_api(name, all_modules) for name in names]
    for api in apis:
        _write_if_changed(out / f"{api.name}.rst", module_page(api))
    for stale in out.glob("*.rst"):
        if stale.stem not in all_modules:
            stale.unlink()
    # kept on the application, not the pickled environment: it holds the objects themselves
    app.public_api_expected = expected_names(apis)  # type: ignore[attr-defined]


def record(app: Sphinx, what: str, name: str, obj: object, options: object,
           lines: list[str]) -> None:
    """autodoc-process-docstring: note each object autodoc documented."""
    if not hasattr(app.env, "public_api_documented"):
        app.env.public_api_documented = set()  # type: ignore[attr-defined]
    app.env.public_api_documented.add(name)  # type: ignore[attr-defined]


def check(app: Sphinx, env: object) -> None:
    """Warn, naming it, for each public name without a docstring or missing from the pages."""
    expected = getattr(app, "public_api_expected", {})
    documented = getattr(env, "public_api_documented", set())
    for name, obj in sorted(expected.items()):
        if not own_doc(obj).strip():
            logger.warning("public name without a docstring: %s", name, type="public_api")
        elif name not in documented:
            logger.warning("public name not in the API reference: %s", name, type="public_api")


def merge(app: Sphinx, env: object, docnames: set[str], other: object) -> None:
    """Parallel reads: the documented names of the other process too."""
    mine = getattr(env, "public_api_documented", set())
    env.public_api_documented = mine | getattr(other, "public_api_documented", set())


@functools.cache
def type_checking_names(module_name: str) -> dict[str, str]:
    """Names a module imports only ``if TYPE_CHECKING:``, to their dotted names."""
    try:
        tree = ast.parse(inspect.getsource(importlib.import_module(module_name)))
    except (OSError, TypeError):
        return {}
    names = {}
    for node in tree.body:
        test = getattr(node, "test", None)
        if not (isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(test)):
            continue
        for imp in node.body:
            if isinstance(imp, ast.ImportFrom) and imp.module and imp.level == 0:
                for alias in imp.names:
                    names[alias.asname or alias.name] = f"{imp.module}.{alias.name}"
    return names


def qualify_signature(app: Sphinx, what: str, name: str, obj: object, options: object,
                      signature: str | None, return_annotation: str | None
                      ) -> tuple[str | None, str | None] | None:
    """autodoc-process-signature: qualify the names imported only for type checking.

    autodoc cannot evaluate them, so it leaves them bare (``Case``), and a bare name defined in
    several modules is an ambiguous reference; the module's own import says which one it is.
    """
    module = inspect.getmodule(obj)
    if module is None or not (signature or return_annotation):
        return None
    names = type_checking_names(module.__name__)
    if not names:
        return None
    pattern = re.compile(r"(?<![\w.])(" + "|".join(map(re.escape, names)) + r")(?!\w)")

    def qualify(text: str | None) -> str | None:
        return pattern.sub(lambda m: names[m.group(1)], text) if text else text

    return qualify(signature), qualify(return_annotation)


def declared_parameters(app: Sphinx, what: str, name: str, obj: object, options: object,
                        lines: list[str]) -> None:
    """autodoc-process-docstring: a table of the parameters a :class:`Schema` declares.

    The fields of an options schema or of an element's ``Parameters`` are what a user sets
    (``--psi``, ``obs.psi``); pydantic keeps them out of the class, so autodoc alone shows none.
    """
    from cosim.control.parameters import Schema, parameter_infos

    if what != "class" or not (inspect.isclass(obj) and issubclass(obj, Schema)):
        return
    infos = parameter_infos(obj)
    if not infos:
        return
    lines += ["", ".. rubric:: Declared parameters", "", ".. list-table::",
              "   :header-rows: 1", "", "   * - name", "     - default", "     - unit",
              "     - range", "     - description"]
    for info in infos.values():
        bounds = ", ".join(f"{key} {value:g}" for key, value in info.bounds)
        lines += [f"   * - ``{info.name}``", f"     - ``{info.default!r}``",
                  f"     - {info.unit}", f"     - {bounds}", f"     - {info.description}"]


def schema_signature(app: Sphinx, what: str, name: str, obj: object, options: object,
                     signature: str | None, return_annotation: str | None
                     ) -> tuple[str, None] | None:
    """autodoc-process-signature: a :class:`Schema` takes its declared parameters by keyword.

    pydantic's signature spells out every field's validators (lines of ``Annotated[...]``);
    the table of :func:`declared_parameters` says the same readably.
    """
    from cosim.control.parameters import Schema

    if what == "class" and inspect.isclass(obj) and issubclass(obj, Schema):
        return "(**parameters)", None
    return None


def _lookup(dotted: str) -> object | None:
    """The object a dotted name denotes, importing its longest module prefix; None if none."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        return obj
    return None


def resolve_by_import(app: Sphinx, env: object, node: object, contnode: object) -> object:
    """missing-reference: a Python name that is not where the reference looks for it.

    ``cosim.control.LoopElement`` (a re-export) or ``LoopOptions`` written in a module that
    imports it: the name is looked up as Python would (as written, then in the module the
    reference is written in) and the reference goes to where the object is defined and
    documented. Returns None (the reference stays unresolved) when that is not documented.
    """
    if node.get("refdomain") != "py":
        return None
    target, module = node["reftarget"], node.get("py:module")
    domain = env.get_domain("py")
    for dotted in (target, f"{module}.{target}" if module else None):
        obj = _lookup(dotted) if dotted else None
        if obj is None:
            continue
        if is_class(obj) or is_function(obj):
            canonical = f"{inspect.unwrap(obj).__module__}.{obj.__qualname__}"
        else:  # a constant: the one documented constant of that name that is this object
            last = dotted.rpartition(".")[2]
            same = [name for name in domain.objects
                    if name.rpartition(".")[2] == last and _lookup(name) is obj]
            canonical = same[0] if len(same) == 1 else dotted
        if canonical == dotted:
            return None
        return domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"],
                                   canonical, node, contnode)
    return None


def setup(app: Sphinx) -> dict:
    """Register the configuration value and the hooks."""
    app.add_config_value("public_api_packages", [], "env")
    app.connect("builder-inited", generate)
    app.connect("autodoc-process-docstring", record)
    app.connect("autodoc-process-docstring", declared_parameters)
    app.connect("autodoc-process-signature", schema_signature)  # the first answer counts
    app.connect("autodoc-process-signature", qualify_signature)
    app.connect("env-merge-info", merge)
    app.connect("env-check-consistency", check)
    app.connect("missing-reference", resolve_by_import)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
