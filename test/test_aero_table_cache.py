"""The on-disk cache of the rotor's CP/CT/CQ table (turbine/aero_table_cache.py): what it returns is the table the
rotor computes, bit for bit; any input change gives another key; a damaged file is rebuilt; it can be turned off;
and with it the graph's turbine nodes start without building a rotor (issue 14: 1.5-2 CPU s each)."""
import json
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from flightwind_ros.turbine import aero_table_cache as atc
from flightwind_ros.turbine import graph_params as tr


@pytest.fixture
def cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("FLIGHTWIND_CACHE_DIR", str(d))
    monkeypatch.setattr(tr, "_ROTORS", {})
    monkeypatch.setattr(tr, "_TABLES", {})
    return d


@pytest.fixture(scope="module")
def rotor_inputs():
    from flightwind_ros.nodes.turbine_controller import TurbineControllerNode

    p = TurbineControllerNode.full_schema().validate({})
    values, rotor_file, _ = tr._rotor_inputs(p)
    return p, values, rotor_file


@pytest.fixture(scope="module")
def reference_table(rotor_inputs):
    from flightwind_ros.turbine.bem import BladeElementMomentum

    _, values, rotor_file = rotor_inputs
    return BladeElementMomentum.from_params(values, base=rotor_file).aero_table()


def same_table(a, b):
    for k in ("tsr", "pitch_rad", "cp", "ct", "cq", "converged"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert (a.rho, a.radius_m) == (b.rho, b.radius_m)


def test_stored_table_is_the_rotors_own_and_is_loaded_next_time(cache, rotor_inputs, reference_table):
    _, values, rotor_file = rotor_inputs
    first = atc.cached_aero_table(values, rotor_file, lambda: reference_table)
    assert first is reference_table
    files = list(cache.glob("aero_table-*.npz"))
    assert len(files) == 1

    def must_not_build():
        raise AssertionError("the cache holds this table")
    loaded = atc.cached_aero_table(values, rotor_file, must_not_build)
    same_table(loaded, reference_table)
    # the interpolation the plant and controller use gives the same numbers
    for tsr, pitch in ((7.5, 0.0), (3.3, 0.21), (11.9, 0.05)):
        assert loaded.coefficients(tsr, pitch) == reference_table.coefficients(tsr, pitch)


def test_every_input_enters_the_key(tmp_path, rotor_inputs):
    _, values, rotor_file = rotor_inputs
    base = atc.table_key(values, rotor_file)
    assert atc.table_key(dict(values), rotor_file) == base
    assert atc.table_key({**values, "shear_exponent": values["shear_exponent"] + 0.01}, rotor_file) != base
    # a data file's content (a copy of the rotor folder with one airfoil's last line changed)
    copy = tmp_path / "rotor"
    shutil.copytree(rotor_file.parent, copy)
    from flightwind_ros.core.paths import resolve

    polar = resolve(values["airfoil_files"][-1], copy / "rotor.yaml")
    assert atc.table_key(values, copy / "rotor.yaml") == base
    polar.write_text(polar.read_text() + "\n")
    assert atc.table_key(values, copy / "rotor.yaml") != base


def test_damaged_file_is_rebuilt_and_disabled_cache_builds_every_time(cache, monkeypatch, rotor_inputs,
                                                                      reference_table):
    _, values, rotor_file = rotor_inputs
    atc.cached_aero_table(values, rotor_file, lambda: reference_table)
    (path,) = cache.glob("aero_table-*.npz")
    path.write_bytes(path.read_bytes()[:1000])
    builds = []
    table = atc.cached_aero_table(values, rotor_file, lambda: builds.append(1) or reference_table)
    assert builds == [1] and table is reference_table
    same_table(atc.cached_aero_table(values, rotor_file, lambda: pytest.fail("rebuilt twice")), reference_table)

    monkeypatch.setenv("FLIGHTWIND_CACHE_DIR", "off")
    assert atc.cache_dir() is None
    for _ in range(2):
        atc.cached_aero_table(values, rotor_file, lambda: builds.append(1) or reference_table)
    assert builds == [1, 1, 1]


def test_graph_nodes_get_the_cached_table(cache, rotor_inputs, reference_table):
    """The node-side builders: the table from the cache is the rotor's, and the quasi-steady plant/controller
    simulation built on it has the rotor's radius and air density."""
    p, values, rotor_file = rotor_inputs
    atc.cached_aero_table(values, rotor_file, lambda: reference_table)
    same_table(tr.aero_table(p), reference_table)
    assert tr._ROTORS == {}                     # no rotor was built
    sim = tr.mechanical_simulation(p, controller=True)
    assert sim.aero is tr.aero_table(p)
    rotor, table = tr.rotor_model(p)            # the unsteady model's path still builds the rotor
    assert table is tr.aero_table(p) and rotor.radius_m == table.radius_m and rotor.rho == table.rho


_BUILD_TURBINE_NODES = textwrap.dedent("""
    import json, sys
    import rclpy
    from flightwind_ros.graph.scenario import node_class

    rclpy.init()
    found = {}
    for name, exe, files in json.loads(sys.argv[1]):
        args = ["--ros-args", "-r", f"__node:={name}"] + [a for f in files for a in ("--params-file", f)]
        node = node_class(exe)(cli_args=args, autostart=False)
        found[name] = sorted(m for m in ("scipy.interpolate", "flightwind_ros.turbine.bem_numba")
                             if m in sys.modules)
        node.destroy_node()
    rclpy.shutdown()
    print(json.dumps(found))
""")


def test_turbine_nodes_start_without_building_a_rotor(cache, tmp_path):
    """`flightwind run` resolves the scenario (which computes the table once, for the initial operating point,
    and stores it); the turbine plant and controller then build from the stored table: no airfoil fits, no
    BEM kernels (scipy.interpolate, which the spline fits import, is not loaded at all)."""
    import os

    from flightwind_ros.graph.scenario import load_graph_scenario

    plan = load_graph_scenario("default.yaml", 2.0)
    assert len(list(cache.glob("aero_table-*.npz"))) == 1
    files = plan.write_param_files(tmp_path)
    nodes = [(n.name, n.executable, files[n.name]) for n in plan.nodes
             if n.executable in ("turbine_plant", "turbine_controller")]
    assert len(nodes) == 2
    out = subprocess.run([sys.executable, "-c", _BUILD_TURBINE_NODES, json.dumps(nodes)], capture_output=True,
                         text=True, timeout=300, env={**os.environ, "FLIGHTWIND_CACHE_DIR": str(cache)})
    assert out.returncode == 0, out.stderr[-3000:]
    found = json.loads(out.stdout.strip().splitlines()[-1])
    assert found == {n[0]: [] for n in nodes}, found
