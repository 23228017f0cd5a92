"""The public surface of the protocol package: ``__all__`` lists exactly the public names."""

from __future__ import annotations

import importlib
import inspect

import pytest

import protocol

PUBLIC_MODULES = [
    "protocol.catalogue",
    "protocol.datavalue",
    "protocol.errors",
    "protocol.frame",
    "protocol.keys",
    "protocol.roles",
    "protocol.session",
    "protocol.status",
    "protocol.tag_table",
]


@pytest.mark.parametrize("module_name", PUBLIC_MODULES)
def test_all_lists_every_public_name_defined_in_the_module(module_name: str) -> None:
    module = importlib.import_module(module_name)
    exported = set(module.__all__)
    assert len(exported) == len(module.__all__), "duplicates in __all__"
    assert all(hasattr(module, name) for name in exported)
    defined_here = {
        name
        for name, member in vars(module).items()
        if not name.startswith("_")
        and (inspect.isclass(member) or inspect.isfunction(member))
        and getattr(member, "__module__", None) == module_name
    }
    assert defined_here <= exported


@pytest.mark.parametrize("module_name", PUBLIC_MODULES)
def test_every_exported_name_has_a_docstring_or_is_a_constant(module_name: str) -> None:
    module = importlib.import_module(module_name)
    for name in module.__all__:
        member = getattr(module, name)
        if inspect.isclass(member) or inspect.isfunction(member):
            assert inspect.getdoc(member), f"{module_name}.{name} has no docstring"


def test_package_reexports_resolve_to_the_defining_modules() -> None:
    for name in protocol.__all__:
        member = getattr(protocol, name)
        assert member.__module__.startswith("protocol.")
