"""The public surface of the bench's modules: ``__all__`` lists exactly the public names, each documented."""

from __future__ import annotations

import importlib
import inspect

import pytest

MODULES = [
    "server_controller.tag_server",
    "server_controller._server_control",
    "runtime.pacing",
    "server_controller._server_space",
    "server_controller._server_writes",
    "server_controller._server_intake",
    "client_plant.runner",
    "client_plant._runner_io",
    "hil_bench.bench",
    "hil_bench.tools",
    "hil_bench.cli_bench",
    "hil_bench.up",
    "runtime.errors",
    "runtime.signals",
    "runtime.process",
    "runtime.watchdog",
    "client_plant.plant",
    "client_plant.diesel",
    "client_plant.gas_turbine",
    "client_plant.governor",
    "client_plant.prime_mover",
    "client_plant.hull",
    "client_plant.rudder",
    "client_plant.ship_motion",
    "client_plant.propeller",
    "client_plant.pitch_mechanism",
    "client_plant.shaftline",
    "runtime.scalar",
    "runtime.switch",
    "server_controller.blocks",
    "server_controller.adaptive",
    "server_controller.shaftline",
    "server_controller.ship_controller",
    "runtime.jit",
    "offline.compiled",
    "offline.bench_run",
    "offline.compare",
    "offline.compare_command",
    "offline.compare_plots",
    "runtime.kernel_cache",
    "runtime.role_log",
    "runtime.browse",
    "runtime.section",
    "runtime.undeclare",
    "opcua_gateway",
    "opcua_gateway.server",
    "opcua_gateway._address_space",
    "opcua_gateway._values",
    "opcua_gateway._bench_link",
    "opcua_gateway._events",
    "opcua_gateway._endpoint",
    "opcua_gateway._identity",
    "opcua_gateway._secure",
    "opcua_gateway._users",
    "opcua_gateway._plc_map",
    "opcua_gateway.external",
    "opcua_gateway.plc",
    "server_controller._server_external",
    "client_plant.stepper",
    "offline.cluster",
    "client_plant.fmu_map",
    "client_plant.fmu_plant",
    "client_plant.fmu_export",
    "client_plant.ship_fmu",
    "offline.fmu_run",
]


@pytest.mark.parametrize("module_name", MODULES)
def test_all_lists_every_public_class_and_function_defined_in_the_module(module_name: str) -> None:
    module = importlib.import_module(module_name)
    assert len(set(module.__all__)) == len(module.__all__), "duplicates in __all__"
    assert all(hasattr(module, name) for name in module.__all__)
    defined_here = {
        name
        for name, member in vars(module).items()
        if not name.startswith("_")
        and (inspect.isclass(member) or inspect.isfunction(member))
        and member.__module__ == module_name
    }
    assert defined_here <= set(module.__all__)


@pytest.mark.parametrize("module_name", MODULES)
def test_every_public_class_function_and_method_has_a_docstring(module_name: str) -> None:
    module = importlib.import_module(module_name)
    assert inspect.getdoc(module)
    for name in module.__all__:
        member = getattr(module, name)
        if not (inspect.isclass(member) or inspect.isfunction(member)):
            continue
        assert inspect.getdoc(member), f"{module_name}.{name}"
        if inspect.isclass(member):
            for attribute, value in vars(member).items():
                if not attribute.startswith("_") and inspect.isfunction(value):
                    assert value.__doc__, f"{module_name}.{name}.{attribute}"
