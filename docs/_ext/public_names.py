"""What is public in the documented packages: the rule the API reference states and its build
checks (``public_api.py``), kept apart from Sphinx so that the tests can use it.

- a module or package whose dotted name has no part starting with ``_`` (``__main__`` and
  ``_build`` are out);
- in a module with ``__all__``: the names it lists;
- in a module without: the classes and functions whose ``__module__`` is that module (defined
  there, not imported), and the constants its own top-level statements assign (UPPER_CASE
  names, type aliases), whose names do not start with ``_``;
- in a public class: the methods and properties it defines itself, not starting with ``_``.

A name defined in another public module is documented there and linked from here (a
re-export); everything else public is documented in its module.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import importlib
import inspect
import pkgutil
import types
import typing
from dataclasses import dataclass, field
from types import ModuleType


@dataclass
class ModuleApi:
    """The public face of one module: what it defines and what it re-exports."""

    name: str
    module: ModuleType
    submodules: list[str] = field(default_factory=list)
    defined: dict[str, object] = field(default_factory=dict)
    reexported: dict[str, str] = field(default_factory=dict)  # name -> canonical dotted name


def _is_public_module(name: str) -> bool:
    return not any(part.startswith("_") for part in name.split("."))


def public_module_names(packages: list[str]) -> list[str]:
    """Every public module of ``packages`` (the packages included), sorted by name.

    Raises
    ------
    ImportError
        A package or module that does not import (the reference cannot be built without it).
    """
    names: set[str] = set()
    for package in packages:
        pkg = importlib.import_module(package)
        names.add(package)
        for info in pkgutil.walk_packages(pkg.__path__, prefix=f"{package}.",
                                          onerror=_raise_import_error):
            if _is_public_module(info.name):
                names.add(info.name)
    return sorted(names)


def _raise_import_error(name: str) -> None:
    raise ImportError(f"the API reference cannot import {name}")


def _defined_here(obj: object, module: str) -> bool:
    return ((is_class(obj) or is_function(obj))
            and getattr(obj, "__module__", None) == module)


def _canonical(obj: object) -> str | None:
    """``module.qualname`` of a class or function, None for data."""
    if is_class(obj) or is_function(obj):
        return f"{obj.__module__}.{obj.__qualname__}"
    return None


def module_api(name: str, all_modules: set[str]) -> ModuleApi:
    """The public names of module ``name`` (see the module docstring for the rule)."""
    module = importlib.import_module(name)
    api = ModuleApi(name, module)
    api.submodules = sorted(m for m in all_modules if m.rpartition(".")[0] == name)
    listed = getattr(module, "__all__", None)
    if listed is not None:
        names = list(listed)
    else:
        names = [n for n, v in vars(module).items()
                 if not n.startswith("_") and _defined_here(v, name)]
        names += [n for n in assigned_names(module) if n not in names and _constant(module, n)]
    for attr in names:
        obj = getattr(module, attr)
        if inspect.ismodule(obj):
            continue
        canonical = _canonical(obj)
        home = canonical.rpartition(".")[0] if canonical else name
        # a name defined in another public module is documented there, linked from here
        if canonical and home != name and home in all_modules and "." not in obj.__qualname__:
            api.reexported[attr] = canonical
        else:
            api.defined[attr] = obj
    return api


def _constant(module: ModuleType, attr: str) -> bool:
    """An assigned name that is public API: an UPPER_CASE constant or table, or a type alias
    (``Vector3 = tuple[float, float, float]``); not a ``logger`` or a module's own path."""
    if not hasattr(module, attr):
        return False
    obj = getattr(module, attr)
    return attr.isupper() or is_alias(obj) or is_class(obj) or is_function(obj)


def assigned_names(module: ModuleType) -> list[str]:
    """The public names the module's own top-level statements assign (its constants, tables
    and type aliases), in source order; imported names are not among them."""
    try:
        tree = ast.parse(inspect.getsource(module))
    except (OSError, TypeError):
        return []
    names: list[str] = []
    for node in tree.body:
        if isinstance(node, ast.Assign):
            targets = node.targets
        elif isinstance(node, ast.AnnAssign) and node.value is not None:
            targets = [node.target]
        else:
            continue
        for target in targets:
            for leaf in ast.walk(target):  # a, b = ... assigns both
                if (isinstance(leaf, ast.Name) and not leaf.id.startswith("_")
                        and leaf.id not in names):
                    names.append(leaf.id)
    return names


def public_members(cls: type) -> list[str]:
    """The methods and properties ``cls`` defines itself, not starting with ``_``."""
    found = []
    for attr, value in vars(cls).items():
        if attr.startswith("_"):
            continue
        if (isinstance(value, (staticmethod, classmethod, property, functools.cached_property))
                or is_function(value)):
            found.append(attr)
    return found


def is_alias(obj: object) -> bool:
    """A type alias (``tuple[str, int]``, ``Callable[[], object]``, ``int | None``)."""
    return isinstance(obj, (types.GenericAlias, types.UnionType, typing._GenericAlias))


def is_class(obj: object) -> bool:
    """A class, not a type alias of one."""
    return inspect.isclass(obj) and not is_alias(obj)


def is_function(obj: object) -> bool:
    """A function (Python or builtin, or one wrapped by a decorator such as ``lru_cache``)."""
    return (inspect.isfunction(obj) or inspect.isbuiltin(obj)
            or (callable(obj) and not inspect.isclass(obj)
                and inspect.isfunction(inspect.unwrap(obj))))


def expected_names(apis: list[ModuleApi]) -> dict[str, object]:
    """Every public module, class, function, method and property, by its documented name."""
    expected: dict[str, object] = {}
    for api in apis:
        expected[api.name] = api.module
        for attr, obj in api.defined.items():
            if not (is_class(obj) or is_function(obj)):
                continue  # data: documented where a module lists it, a docstring optional
            target = f"{api.name}.{attr}"
            expected[target] = obj
            if is_class(obj):
                for member in public_members(obj):
                    expected[f"{target}.{member}"] = getattr(obj, member)
    return expected


def own_doc(obj: object) -> str:
    """``obj``'s docstring as its author wrote it: a class's own (``inspect.getdoc`` would give
    its base's, and ``dataclass`` writes the signature where there is none); a method's or
    property's, else the one it overrides (autodoc shows that one)."""
    if inspect.isclass(obj):
        doc = obj.__dict__.get("__doc__") or ""
        if dataclasses.is_dataclass(obj) and doc.startswith(f"{obj.__name__}("):
            return ""
        return inspect.cleandoc(doc)
    return inspect.getdoc(obj) or ""
