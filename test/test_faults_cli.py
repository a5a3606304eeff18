"""``flightwind faults list``: every kind of each catalogue with its parameters, units, defaults and allowed
ranges, as text and as JSON; the systems' own catalogues list every kind they declare."""
import json

import pytest

from flightwind_ros.cli import main
from flightwind_ros.core.faults import FaultCatalogue, FaultKind
from flightwind_ros.core.params import Param
from flightwind_ros.nodes import fault_hooks

QUAD = FaultCatalogue("quad", [FaultKind("probe_loss", "quad", "one rotor loses thrust", "plant",
                                         (Param("thrust_factor", 0.7, "remaining thrust", "1", min=0.0, max=1.0),),
                                         "controller lands")])
TURBINE = FaultCatalogue("turbine", [FaultKind("probe_dip", "turbine", "a voltage dip", "grid",
                                               (Param("residual_pu", 0.2, "residual voltage", "pu", min=0.0,
                                                      max=1.0),))])


@pytest.fixture
def catalogues(monkeypatch):
    monkeypatch.setitem(fault_hooks.CATALOGUE_OVERRIDES, "quad", QUAD)
    monkeypatch.setitem(fault_hooks.CATALOGUE_OVERRIDES, "turbine", TURBINE)


def test_list_text(catalogues, capsys):
    assert main(["faults", "list"]) == 0
    out = capsys.readouterr().out
    assert "quad probe_loss  (applied in plant): one rotor loses thrust" in out
    assert "response: controller lands" in out
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("thrust_factor"))
    assert "0.7" in line and "in [0.0, 1.0]" in line and "remaining thrust" in line
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("residual_pu"))
    assert " pu " in line and "in [0.0, 1.0]" in line
    assert out.count("start_s") == 2 and out.count("duration_s") == 2     # the common parameters, per kind


def test_list_json_one_system(catalogues, capsys):
    assert main(["faults", "list", "--system", "turbine", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [r["kind"] for r in doc["faults"]] == ["probe_dip"]
    params = {p["name"]: p for p in doc["faults"][0]["params"]}
    assert set(params) == {"start_s", "duration_s", "residual_pu"}
    assert params["residual_pu"]["unit"] == "pu" and params["start_s"]["unit"] == "s"


def test_bad_system_is_refused(capsys):
    with pytest.raises(SystemExit) as err:
        main(["faults", "list", "--system", "boat"])
    assert err.value.code == 2 and "boat" in capsys.readouterr().err


@pytest.mark.parametrize("system", ["quad", "turbine"])
def test_systems_catalogues_listed(system, capsys):
    try:
        cat = fault_hooks.fault_catalogue(system)
    except ModuleNotFoundError:
        pytest.skip(f"{system}: no fault catalogue yet")
    assert main(["faults", "list", "--system", system, "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["faults"]
    assert sorted(r["kind"] for r in rows) == sorted(cat.kinds)
    for r in rows:
        assert r["summary"] and r["applies_in"], r["kind"]
        for p in r["params"]:
            assert p["description"] and p["allowed"].startswith("expected"), (r["kind"], p["name"])
