"""Imports run one way: ``cli`` -> ``graph`` -> ``nodes`` -> models -> ``core``: graph orchestration above the
nodes, the nodes above the models, the models pure (no rclpy, no graph), core below everything. The command
layer on top is the ``flightwind`` command (``cli.py``, ``*_cli.py``) and the station's web app (``app.py``).

Every ``import`` statement of the package is read from the source (function-level ones too: a lazy
import is still a dependency), so the check needs no ROS and imports nothing.
"""
import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "flightwind_ros"

#: rank of each layer: a module may import its own layer and the layers ranked below it
LAYERS = {"cli": 4, "graph": 3, "nodes": 2, "models": 1, "core": 0}
#: subpackages that are neither orchestration, nodes nor core: the models (quad, turbine, wind, mavlink,
#: bag, analysis and any package added later, campaign, station, ...) share one layer
NAMED = {"graph": "graph", "nodes": "nodes", "core": "core"}


def layer(module: str) -> str:
    """Layer of a ``flightwind_ros...`` module name."""
    parts = module.split(".")
    if parts[-1] in ("cli", "app") or parts[-1].endswith("_cli"):
        return "cli"          # the `flightwind` command, its sub-commands and the station's web app sit on top
    if len(parts) == 1 or parts[1] == "__init__":
        return "core"         # the package root: __version__
    return NAMED.get(parts[1], "models")


def module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every flightwind_ros import in ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    here = module_name(path).split(".")
    package = here if path.name == "__init__.py" else here[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "flightwind_ros"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "flightwind_ros":
                continue
            # `from pkg import name`: the submodule when `name` is one (`from flightwind_ros.quad import plant_cli`)
            out += [(node.lineno, f"{mod}.{a.name}" if _is_module(f"{mod}.{a.name}") else mod) for a in node.names]
    return out


def _is_module(name: str) -> bool:
    p = PKG.parent.joinpath(*name.split("."))
    return p.with_suffix(".py").is_file() or (p / "__init__.py").is_file()


#: upward imports that exist and are to be removed by the owners of those files; listed here so that no new one
#: can appear, and so that this list must shrink when one goes (see the last test)
KNOWN_UPWARD: set[tuple[str, str]] = set()


def upward_imports() -> dict[tuple[str, str], str]:
    """(importer, imported) -> where, for every import against the layer order."""
    bad = {}
    for path in sorted(PKG.rglob("*.py")):
        me = module_name(path)
        mine = layer(me)
        for line, target in imports(path):
            theirs = layer(target)
            if LAYERS[theirs] > LAYERS[mine]:
                bad.setdefault((me, target), f"{path.relative_to(PKG.parent)}:{line}: {mine} module imports "
                                             f"{theirs} module {target}")
    return bad


def test_layers_of_known_modules():
    assert layer("flightwind_ros.cli") == layer("flightwind_ros.graph.cli") == layer("flightwind_ros.turbine.bem_cli") \
        == layer("flightwind_ros.station.app") == "cli"
    assert layer("flightwind_ros.graph.runner") == "graph"
    assert layer("flightwind_ros.nodes.turbine_plant") == "nodes"
    assert layer("flightwind_ros.turbine.graph_params") == layer("flightwind_ros.bag.writer") == "models"
    assert layer("flightwind_ros.core.params") == layer("flightwind_ros") == "core"


def test_the_scanner_sees_relative_lazy_and_submodule_imports():
    """The scanner itself (a check that sees nothing would pass): relative, function-level and
    ``from package import submodule`` imports are all found."""
    found = {m for _, m in imports(PKG / "nodes" / "turbine_plant.py")}
    assert "flightwind_ros.nodes.node_base" in found            # `from .node_base import ...`
    assert "flightwind_ros.turbine.graph_params" in found       # `from flightwind_ros.turbine import graph_params`
    assert "flightwind_ros.core.params" in found
    scenario = {m for _, m in imports(PKG / "graph" / "scenario.py")}
    assert "flightwind_ros.graph.scheduling" in scenario        # inside a function
    assert layer("flightwind_ros.nodes.ros_params") == "nodes" and LAYERS["nodes"] > LAYERS["models"]


def test_imports_run_one_way():
    bad = {k: v for k, v in upward_imports().items() if k not in KNOWN_UPWARD}
    assert not bad, "imports against the layer order cli -> graph -> nodes -> models -> core:\n" + \
        "\n".join(bad.values())


def test_known_upward_imports_still_exist():
    """An entry of KNOWN_UPWARD that has been fixed must leave the list (so it cannot come back unnoticed)."""
    assert KNOWN_UPWARD <= set(upward_imports())


def test_graph_has_no_import_cycle_between_runner_and_scenario():
    runner = {m for _, m in imports(PKG / "graph" / "runner.py")}
    scenario = {m for _, m in imports(PKG / "graph" / "scenario.py")}
    assert "flightwind_ros.graph.scenario" in runner and "flightwind_ros.graph.runner" not in scenario


@pytest.mark.parametrize("package", ["core", "quad", "turbine", "wind", "bag", "analysis", "mavlink"])
def test_models_and_core_never_import_rclpy_at_module_level(package):
    """Pure packages: no module-level rclpy / ROS message import (nodes and CLI-level helpers may)."""
    for path in sorted((PKG / package).rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in tree.body:
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            assert not any(n.split(".")[0] == "rclpy" for n in names), f"{path}: {node.lineno}"
