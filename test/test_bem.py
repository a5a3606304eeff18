"""Steady BEM (flightwind_ros.turbine.bem) against CCBlade's NREL 5-MW test, published CP data and
momentum theory."""
import json
import logging
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

from flightwind_ros.cli import main
from flightwind_ros.core.params import ConfigError
from flightwind_ros.core.paths import config_path
from flightwind_ros.turbine import bem
from flightwind_ros.turbine.bem import ROTOR_SCHEMA, BladeElementMomentum

NREL = config_path("turbines", "nrel5mw")

# ---- CCBlade's published NREL 5-MW test: WISDEM/CCBlade test/test_ccblade.py, TestNREL5MW.test_thrust_torque
# (operating points Uinf [m/s], Omega [rpm], pitch [deg] and reference Pref [kW], Tref [kN], Qref [kN m];
# CCBlade asserts |dQ| < 0.15 MN m, |dP| < 0.2 MW, |dT| < 0.15 MN for Uinf < 15 m/s after removing
# m_rotor g sin(5 deg) = 110 t * 9.81 * sin 5 deg = 94.05 kN of rotor weight from Tref).
CC_U = np.array([3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14], dtype=float)
CC_RPM = np.array([6.972, 7.183, 7.506, 7.942, 8.469, 9.156, 10.296, 11.431, 11.890, 12.100, 12.100, 12.100])
CC_PITCH = np.array([0, 0, 0, 0, 0, 0, 0, 0, 0, 3.823, 6.602, 8.668])
CC_P_KW = np.array([42.9, 188.2, 427.9, 781.3, 1257.6, 1876.2, 2668.0, 3653.0, 4833.2, 5296.6, 5296.6, 5296.6])
CC_T_KN = np.array([171.7, 215.9, 268.9, 330.3, 398.6, 478.0, 579.2, 691.5, 790.6, 690.0, 608.4, 557.9])
CC_Q_KNM = np.array([58.8, 250.2, 544.3, 939.5, 1418.1, 1956.9, 2474.5, 3051.1, 3881.3, 4180.1, 4180.1, 4180.1])
ROTOR_WEIGHT_KN = 110.0 * 9.81 * math.sin(math.radians(5.0))

# ---- ROSCO Test_Cases/NREL-5MW/Cp_Ct_Cq.NREL5MW.txt (NREL/ROSCO, CCBlade-generated), pitch 0 column
ROSCO_CP_PITCH0 = {5.0: 0.342452, 6.0: 0.434596, 7.0: 0.462253, 7.5: 0.465861, 8.0: 0.465005,
                   9.0: 0.452807, 10.0: 0.431280}


@pytest.fixture(scope="module")
def rotor():
    return BladeElementMomentum.from_config(None)


@pytest.fixture(scope="module")
def ccblade_rotor():
    return BladeElementMomentum.from_config(NREL / "rotor_ccblade.yaml")


def _ccblade_deltas(rot):
    m = rot.solve_many(CC_U, CC_RPM * math.pi / 30.0, np.radians(CC_PITCH))
    assert m["converged"].all()
    return (m["power_w"] / 1e6 - CC_P_KW / 1e3, m["torque_nm"] / 1e6 - CC_Q_KNM / 1e3,
            m["thrust_n"] / 1e6 - (CC_T_KN - ROTOR_WEIGHT_KN) / 1e3)


@pytest.mark.parametrize("cfg", ["rotor_ccblade.yaml", "rotor.yaml"])
def test_reproduces_ccblade_nrel5mw_table(cfg):
    rot = BladeElementMomentum.from_config(NREL / cfg)
    # CCBlade's inputs, stated explicitly (they are also the shipped values)
    p = rot.params
    assert (p["rho_kg_m3"], p["mu_pa_s"], p["precone_deg"], p["tilt_deg"], p["shear_exponent"],
            p["hub_height_m"], p["sectors"]) == (1.225, 1.81206e-5, 2.5, -5.0, 0.2, 90.0, 8)
    assert p["tip_loss"] and p["hub_loss"] and p["wake_rotation"] and p["drag_in_induction"]
    dp, dq, dt = _ccblade_deltas(rot)
    for u, a, b, c in zip(CC_U, dp, dq, dt):
        print(f"{cfg} U={u:4.0f}  dP {a:+.4f} MW  dQ {b:+.4f} MN m  dT {c:+.4f} MN")
    assert np.all(np.abs(dp) < 0.2)
    assert np.all(np.abs(dq) < 0.15)
    assert np.all(np.abs(dt) < 0.15)


def test_raw_linear_polars_fall_outside_ccblade_tolerance_at_14ms():
    """The documented modelling choice: without CCBlade's spline smoothing the 14 m/s point fails."""
    rot = BladeElementMomentum.from_config(NREL / "rotor_ccblade.yaml", overrides={"polar_smoothing": "linear"})
    dp, dq, _ = _ccblade_deltas(rot)
    assert abs(dp[-1]) > 0.2 or abs(dq[-1]) > 0.15
    assert np.all(np.abs(dp[:-3]) < 0.2)


def test_cp_max_of_uniform_inflow_rotor_matches_jonkman(rotor):
    """Jonkman et al. 2009 (NREL/TP-500-38060) sec. 7: peak CP 0.482 at TSR 7.55, pitch 0 (uniform inflow)."""
    rot = BladeElementMomentum.from_config(None, overrides={"shear_exponent": 0.0, "tilt_deg": 0.0})
    table = rot.cp_ct_table(np.arange(6.0, 9.01, 0.25), np.radians(np.arange(-2.0, 2.01, 0.5)))
    cp, tsr, pitch = table.max_cp()
    assert cp == pytest.approx(0.482, abs=0.01)
    assert 7.0 <= tsr <= 8.0
    assert abs(math.degrees(pitch)) <= 1.0


def test_shipped_rotor_cp_matches_rosco_table(rotor):
    table = rotor.cp_ct_table(np.array(list(ROSCO_CP_PITCH0)), np.radians([0.0, 0.5]))
    np.testing.assert_allclose(table.cp[0], list(ROSCO_CP_PITCH0.values()), atol=0.01)
    cp, tsr, _ = rotor.cp_ct_table(np.arange(5.0, 10.01, 0.5), np.radians([-1.0, 0.0, 1.0])).max_cp()
    assert cp == pytest.approx(0.466, abs=0.01) and tsr == pytest.approx(7.5, abs=0.5)


# ---------------------------------------------------------------- momentum theory on an ideal rotor
def _ideal_rotor(tmp_path, **switches):
    alpha = np.arange(-180.0, 180.01, 1.0)
    rows = [f"{a:.2f} {math.pi * math.sin(2 * math.radians(a)):.8f} 0.0 0.0" for a in alpha]
    head = ["ideal flat plate: Cl = pi sin(2 alpha), Cd = 0", "t", "t", "1 n", "1.0 re", "0 ctrl", "10 stall",
            "0 a0", "6.28 slope", "1 cn+", "-1 cn-", "0 acd", "0.0 cdmin"]
    (tmp_path / "plate.dat").write_text("\n".join(head + rows + ["EOT"]) + "\n")
    r = np.linspace(8.0, 60.0, 14)
    lines = ["RNodes AeroTwst DRNodes Chord NFoil PrnElm"]
    for ri in r:
        twist = math.degrees(math.atan(2.0 / (3.0 * 7.0 * ri / 63.0))) - 4.0
        lines.append(f"{ri:.4f} {twist:.4f} 4.0 {2.5 * 40.0 / ri + 0.5:.4f} 1 NOPRINT")
    (tmp_path / "blade.dat").write_text("\n".join(lines) + "\n")
    params = dict(blade_file="blade.dat", airfoil_files=["plate.dat"], polar_smoothing="linear",
                  precone_deg=0.0, tilt_deg=0.0, shear_exponent=0.0, tip_loss=False, hub_loss=False,
                  drag_in_induction=False, high_induction=False, wake_rotation=True)
    params.update(switches)
    path = tmp_path / "rotor.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": params}}))
    return BladeElementMomentum.from_config(path)


@pytest.mark.parametrize("wind, rpm", [(8.0, 9.0), (11.0, 12.0), (6.0, 12.0)])
def test_ideal_rotor_elements_satisfy_momentum_theory(tmp_path, wind, rpm):
    """Losses off, zero drag: annulus thrust 4 pi rho U^2 a(1-a) r and torque 4 pi rho U Omega a'(1-a) r^3."""
    rot = _ideal_rotor(tmp_path)
    om = rpm * math.pi / 30.0
    res = rot.solve(wind, om, 0.0)
    assert res.converged
    r, a, ap = res.r_m, res.a[0], res.ap[0]
    rho = rot.rho
    dT_blades = rot.B * res.np_n_m[0]                  # N/m (precone 0)
    dQ_blades = rot.B * res.tp_n_m[0] * r
    np.testing.assert_allclose(dT_blades, 4 * math.pi * rho * wind ** 2 * a * (1 - a) * r, rtol=1e-6)
    np.testing.assert_allclose(dQ_blades, 4 * math.pi * rho * wind * om * ap * (1 - a) * r ** 3, rtol=1e-6)
    # local thrust coefficient CT = 4a(1-a) <= 1 in the momentum region
    ct_local = dT_blades / (0.5 * rho * wind ** 2 * 2 * math.pi * r)
    np.testing.assert_allclose(ct_local, 4 * a * (1 - a), rtol=1e-6)


def test_betz_limit_never_exceeded(tmp_path, rotor):
    ideal = _ideal_rotor(tmp_path).cp_ct_table(np.arange(1.0, 16.0, 0.5), np.radians(np.arange(-6, 10.1, 1.0)))
    real = rotor.cp_ct_table(np.arange(0.5, 18.1, 0.5), np.radians(np.arange(-5, 20.1, 1.0)))
    betz = 16.0 / 27.0
    assert np.nanmax(ideal.cp) < betz
    assert np.nanmax(ideal.cp) > 0.45                  # the ideal rotor gets close
    assert np.nanmax(real.cp) < betz


# ---------------------------------------------------------------- edge cases and extreme inputs
def test_parked_rotor(rotor):
    res = rotor.solve(10.0, 0.0, 0.0)
    assert res.converged and res.power_w == 0.0
    assert res.thrust_n > 0.0 and res.torque_nm > 0.0          # starting torque of a parked rotor
    assert np.all(res.a == 0.0)


def test_still_air(rotor):
    res = rotor.solve(0.0, 0.0, 0.0)
    assert res.converged and res.power_w == 0.0 and res.thrust_n == 0.0


@pytest.mark.parametrize("wind, rpm", [(0.0, 10.0), (-5.0, 10.0), (10.0, -5.0)])
def test_no_windmill_solution_is_reported(rotor, wind, rpm):
    res = rotor.solve(wind, rpm * math.pi / 30.0, 0.0)
    assert not res.converged
    assert res.n_unconverged > 0 and "no" in res.message
    assert math.isfinite(res.thrust_n) and math.isfinite(res.torque_nm)


@pytest.mark.parametrize("wind, rpm, pitch_deg", [
    (25.0, 12.1, 0.0),      # deep stall (alpha ~ 20-40 deg)
    (3.0, 14.0, -5.0),      # very high TSR (~31): turbulent-wake / propeller-brake states
    (11.4, 12.1, 90.0),     # feathered
    (5.0, 1.0, 0.0),        # very low TSR
])
def test_extreme_inputs_converge_or_report(rotor, wind, rpm, pitch_deg):
    res = rotor.solve(wind, rpm * math.pi / 30.0, math.radians(pitch_deg))
    assert math.isfinite(res.power_w) and math.isfinite(res.thrust_n)
    if res.converged:
        assert res.max_residual < 1e-6
    else:
        assert res.n_unconverged > 0


def test_non_finite_input_raises(rotor):
    with pytest.raises(ValueError, match="wind_m_s"):
        rotor.solve(float("nan"), 1.0, 0.0)


def test_yaw_symmetry_and_power_loss():
    rot = BladeElementMomentum.from_config(None, overrides={"shear_exponent": 0.0, "tilt_deg": 0.0})
    p0 = rot.solve(9.0, 1.1, 0.0).power_w
    p_plus = rot.solve(9.0, 1.1, 0.0, yaw_rad=math.radians(30.0)).power_w
    p_minus = rot.solve(9.0, 1.1, 0.0, yaw_rad=math.radians(-30.0)).power_w
    assert p_plus == pytest.approx(p_minus, rel=1e-6)          # mirror symmetry without shear/tilt
    assert math.cos(math.radians(30)) ** 3 - 0.1 < p_plus / p0 < math.cos(math.radians(30))


def test_symmetric_rotor_uses_one_sector():
    a = BladeElementMomentum.from_config(None, overrides={"shear_exponent": 0.0, "tilt_deg": 0.0, "sectors": 1})
    b = BladeElementMomentum.from_config(None, overrides={"shear_exponent": 0.0, "tilt_deg": 0.0, "sectors": 36})
    assert a.solve(10, 1.2, 0.0).power_w == pytest.approx(b.solve(10, 1.2, 0.0).power_w, rel=1e-12)


# ---------------------------------------------------------------- fast table path
def test_aero_table_matches_full_solve(rotor):
    table = rotor.aero_table()
    for u, rpm, pitch in zip(CC_U, CC_RPM, CC_PITCH):
        om = rpm * math.pi / 30.0
        res = rotor.solve(u, om, math.radians(pitch))
        q, t = table.torque_thrust(u, om, math.radians(pitch))
        assert q == pytest.approx(res.torque_nm, rel=0.02, abs=5e3)
        assert t == pytest.approx(res.thrust_n, rel=0.02)
    assert table.torque_thrust(0.0, 1.0, 0.0) == (0.0, 0.0)
    q_parked, _ = table.torque_thrust(10.0, 0.0, 0.0)
    assert q_parked == pytest.approx(rotor.solve(10.0, 0.0, 0.0).torque_nm, rel=1e-6)


def _rosco_style_read(path):
    """What ROSCO's ``load_from_txt`` (ROSCO toolbox utilities.py / pyFAST's RoscoPerformance reader) does:
    the line after 'Pitch angle' / 'TSR' / 'Wind speed' is the vector; after 'Power' / 'Thrust' / 'Torque'
    one line is skipped and len(TSR) rows of len(pitch) values follow (rows TSR, columns pitch); a file
    whose pitch vector is not found within its first 10 lines is rejected (pyFAST)."""
    pitch = tsr = None
    tabs = {}
    with open(path) as fh:
        for iline, line in enumerate(fh):
            if "Pitch angle" in line:
                pitch = np.array([float(x) for x in fh.readline().split()])
            elif "TSR" in line:
                tsr = np.array([float(x) for x in fh.readline().split()])
            elif "Wind speed" in line:
                fh.readline()
            else:
                for word in ("Power", "Thrust", "Torque"):
                    if word in line:
                        fh.readline()
                        tabs[word] = np.array([[float(x) for x in fh.readline().split()] for _ in range(len(tsr))])
                        assert tabs[word].shape == (len(tsr), len(pitch))
            if pitch is None and iline > 10:
                raise ValueError("pitch vector not found")
    return pitch, tsr, tabs


def test_rosco_file_round_trip(tmp_path, rotor):
    """Orientation and layout as ROSCO reads it (it used to be pitch-rows without the blank line)."""
    tsr = np.array([0.5, 1.0, 4.0, 7.0, 10.0])
    table = rotor.cp_ct_table(tsr, np.radians([0.0, 5.0, 10.0]))
    assert not table.converged.all()                     # TSR 0.5-1.0 with tilt + shear: root cylinders
    path = tmp_path / "Cp_Ct_Cq.txt"
    table.write_rosco(path)
    pitch, t, tabs = _rosco_style_read(path)
    np.testing.assert_allclose(pitch, [0.0, 5.0, 10.0])
    np.testing.assert_allclose(t, tsr)
    for word, ref in (("Power", table.cp), ("Thrust", table.ct), ("Torque", table.cq)):
        np.testing.assert_allclose(tabs[word], ref.T, atol=1e-6)
        assert np.all(np.isfinite(tabs[word]))            # ROSCO's tuning takes np.amax / gradients: no NaN
    text = path.read_text()
    bad = table.unconverged_points()
    assert f"WARNING: {len(bad)} of 15 grid points are not converged" in text.splitlines()[1]
    listed = [ln for ln in text.splitlines() if ln.startswith("#   ")]
    assert sum(len(ln.split(":")[1].split()) for ln in listed) == len(bad)
    back = bem.AeroTable.read_rosco(path)
    np.testing.assert_allclose(back.cp, table.cp, atol=1e-6)


# ---------------------------------------------------------------- configuration errors
def _cfg(tmp_path, **changes):
    base = yaml.safe_load((NREL / "rotor.yaml").read_text())
    params = base["/**"]["ros__parameters"]
    params["blade_file"] = str(NREL / params["blade_file"])
    params["airfoil_files"] = [str(NREL / f) for f in params["airfoil_files"]]
    params.update(changes)
    path = tmp_path / "rotor.yaml"
    path.write_text(yaml.safe_dump(base))
    return path


@pytest.mark.parametrize("changes, key", [
    (dict(blades=0), "blades"),
    (dict(tip_radius_m=1.0), "tip_radius_m"),
    (dict(hub_height_m=50.0), "hub_height_m"),
    (dict(polar_smoothing="cubic"), "polar_smoothing"),
    (dict(rotor_radius=63.0), "rotor_radius"),
    (dict(blade_file="missing.dat"), "blade_file"),
    (dict(airfoil_files=["missing.dat"]), "airfoil"),
])
def test_bad_rotor_files_give_config_errors(tmp_path, changes, key):
    with pytest.raises(ConfigError, match=key) as err:
        BladeElementMomentum.from_config(_cfg(tmp_path, **changes))
    assert "rotor.yaml" in str(err.value)


def test_airfoil_index_out_of_range(tmp_path):
    with pytest.raises(ConfigError, match="airfoil indices"):
        BladeElementMomentum.from_config(_cfg(tmp_path, airfoil_files=[str(NREL / "airfoils_ad13/DU21_A17.dat")]))


def test_schema_defaults_are_the_shipped_file():
    shipped = ROTOR_SCHEMA.load(NREL / "rotor.yaml")
    assert shipped == ROTOR_SCHEMA.defaults()


# ---------------------------------------------------------------- CLI
def test_cli_point_json(capsys):
    rc = main(["bem", "point", "--wind", "10", "--rpm", "11.44", "--pitch", "0", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    for key in ("power_w", "thrust_n", "torque_nm", "cp", "ct", "cq", "converged", "iterations"):
        assert key in out
    assert out["converged"] is True
    assert out["power_w"] == pytest.approx(out["torque_nm"] * 11.44 * math.pi / 30, rel=1e-9)
    assert 3.0e6 < out["power_w"] < 4.0e6


def test_cli_point_overrides_and_unconverged_exit_code(capsys):
    rc = main(["bem", "point", "--wind", "10", "--rpm", "11.44", "--tilt", "0", "--shear", "0", "--json"])
    flat = json.loads(capsys.readouterr().out)
    assert rc == 0
    rc = main(["bem", "point", "--wind", "10", "--rpm", "1", "--json"])     # TSR 0.66: root cylinders
    bad = json.loads(capsys.readouterr().out)
    assert rc == 1 and bad["converged"] is False
    assert flat["cp"] > 0.47


@pytest.mark.parametrize("argv", [
    ["bem", "point", "--wind", "ten", "--rpm", "11"],
    ["bem", "point", "--rpm", "11"],
    ["bem", "surface", "--tsr", "5:2:3"],
])
def test_cli_bad_arguments_are_argparse_errors(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "Traceback" not in capsys.readouterr().err


def test_cli_bad_values_are_config_errors(capsys, tmp_path):
    assert main(["bem", "point", "--wind", "10", "--rpm", "11", "--shear", "5"]) == 2
    assert main(["bem", "point", "--wind", "10", "--rpm", "11", "--turbine", str(tmp_path / "x.yaml")]) == 2
    assert main(["bem", "point", "--wind", "10", "--rpm", "-3"]) == 2
    err = capsys.readouterr().err
    assert "shear_exponent" in err and "Traceback" not in err


@pytest.mark.parametrize("extra, option", [
    (["--pitch", "1e6"], "--pitch"), (["--pitch", "-181"], "--pitch"), (["--yaw", "95"], "--yaw"),
    (["--rpm", "1e6"], "--rpm"), (["--rpm", "40"], "--rpm"),            # 40 rpm: tip speed 264 m/s > Mach 0.6
    (["--wind", "0"], "--wind"), (["--wind", "1e6"], "--wind"), (["--precone", "1e6"], "--precone"),
    (["--tilt", "-90"], "--tilt"), (["--sectors", "0"], "--sectors"), (["--sectors", "100000"], "--sectors"),
    (["--hub-height", "-1"], "--hub-height"),
])
def test_cli_point_range_checks(extra, option, capsys):
    """--pitch 1e6 used to be solved (CP -3.5). Every operating-point and geometry option is range-checked
    before the solve; the message names the option and the allowed range."""
    argv = ["bem", "point", "--wind", "10", "--rpm", "11.44"]
    for i in range(0, len(extra), 2):
        if extra[i] in argv:
            argv[argv.index(extra[i]) + 1] = extra[i + 1]
        else:
            argv += extra[i:i + 2]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"'{option}'" in err and ("must be in" in err or "expected" in err or "tip speed" in err), err
    assert "Traceback" not in err


def test_cli_point_valid_values_are_accepted(capsys):
    assert main(["bem", "point", "--wind", "50", "--rpm", "0", "--pitch", "90", "--json"]) == 0   # parked, feathered
    assert json.loads(capsys.readouterr().out)["converged"] is True
    assert main(["bem", "point", "--wind", "10", "--rpm", "11.44", "--yaw", "-20", "--tilt", "0", "--shear", "0",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["converged"] is True
    # the range ends are inputs, not errors (edge-on rotor: the solver reports non-convergence, exit 1)
    assert main(["bem", "point", "--wind", "10", "--rpm", "11.44", "--yaw", "90", "--pitch", "-180"]) in (0, 1)


def test_cli_surface_flags_unconverged_points(tmp_path, capsys):
    """TSR <= 1.5 with the shipped tilt/shear leaves root-cylinder elements without a root: flagged in the
    ROSCO file, the CSV, the JSON and a warning on stderr."""
    rc = main(["bem", "surface", "--tsr", "0.5:3:6", "--pitch=0:10:3", "--out", str(tmp_path), "--json"])
    captured = capsys.readouterr()
    assert rc == 0
    out = json.loads(captured.out)
    n_bad = out["unconverged_points"]
    assert f"WARNING: {n_bad} of 18 grid points" in captured.err
    assert 0 < n_bad < 18 and len(out["unconverged"]) == n_bad
    assert all(p["tsr"] <= 1.5 for p in out["unconverged"])
    csv = np.loadtxt(tmp_path / "cp_ct_cq.csv", delimiter=",", skiprows=1)
    assert int((csv[:, 5] == 0).sum()) == n_bad
    text = (tmp_path / "Cp_Ct_Cq.txt").read_text()
    assert f"WARNING: {n_bad} of 18 grid points" in text
    _rosco_style_read(tmp_path / "Cp_Ct_Cq.txt")           # still a valid ROSCO file


def test_cli_surface_warns_on_stderr(tmp_path, capfd):
    rc = main(["bem", "surface", "--tsr", "0.5:3:6", "--pitch=0:10:3", "--out", str(tmp_path)])
    err = capfd.readouterr().err
    assert rc == 0 and "WARNING" in err and "Cp_Ct_Cq.txt" in err


def test_cli_surface(tmp_path, capsys):
    rc = main(["bem", "surface", "--tsr", "5:10:6", "--pitch=-1:2:4", "--out", str(tmp_path), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert out["unconverged_points"] == 0
    assert out["cp_max"] == pytest.approx(0.46, abs=0.01) and out["grid"] == [6, 4]
    data = np.loadtxt(tmp_path / "cp_ct_cq.csv", delimiter=",", skiprows=1)
    assert data.shape == (24, 6)
    assert (tmp_path / "cp_surface.png").stat().st_size > 1000
    assert (tmp_path / "Cp_Ct_Cq.txt").exists()


# ---------------------------------------------------------------- backends: numba kernels vs numpy reference
# A grid that crosses every branch: parked, still air, reversed wind and rotation, propeller brake,
# deep stall, Buhl region, feathered, very high TSR (unconverged root cylinders included).
GRID_WIND = [-5.0, 0.0, 3.0, 6.0, 11.4, 16.0, 25.0]
GRID_RPM = [-5.0, 0.0, 2.0, 7.0, 12.1, 20.0]
GRID_PITCH_DEG = [-8.0, 0.0, 4.0, 20.0, 90.0]
LOAD_KEYS = ("power_w", "thrust_n", "torque_nm", "root_flap_moment_nm")
ELEMENT_KEYS = ("np_n_m", "tp_n_m", "a", "ap", "phi", "alpha", "cl", "cd", "F", "re", "residual")


def _grid():
    w, o, p = np.meshgrid(GRID_WIND, np.array(GRID_RPM) * math.pi / 30.0, np.radians(GRID_PITCH_DEG),
                          indexing="ij")
    return w.ravel(), o.ravel(), p.ravel()


def _both(rot, fn):
    out = {}
    for name in ("numpy", "numba"):
        rot.backend = name
        out[name] = fn()
    rot.backend = "numba"
    return out["numpy"], out["numba"]


def test_default_backend_is_numba():
    pytest.importorskip("numba")
    assert BladeElementMomentum.from_config(None).backend == "numba"


@pytest.mark.parametrize("cfg, overrides", [
    ("rotor.yaml", {}),
    ("rotor_ccblade.yaml", {}),
    ("rotor.yaml", dict(shear_exponent=0.0, tilt_deg=0.0)),
    ("rotor.yaml", dict(polar_smoothing="linear", integration="element")),
    ("rotor.yaml", dict(tip_loss=False, hub_loss=True, wake_rotation=False, drag_in_induction=False)),
    ("rotor.yaml", dict(hub_loss=False, high_induction=False, tolerance_rad=1e-6, max_iterations=8)),
])
@pytest.mark.parametrize("yaw_deg", [0.0, 25.0])
def test_backends_agree_over_operating_grid(cfg, overrides, yaw_deg):
    """Same loads (1e-8 relative), same convergence reporting and iteration count on the same inputs."""
    pytest.importorskip("numba")
    rot = BladeElementMomentum.from_config(NREL / cfg, overrides=overrides)
    w, o, p = _grid()
    ref, fast = _both(rot, lambda: rot.solve_many(w, o, p, math.radians(yaw_deg)))
    for key in LOAD_KEYS:
        np.testing.assert_allclose(fast[key], ref[key], rtol=1e-8, atol=1e-6, err_msg=key)
    np.testing.assert_array_equal(fast["converged"], ref["converged"])
    np.testing.assert_array_equal(fast["n_unconverged"], ref["n_unconverged"])
    assert fast["iterations"] == ref["iterations"]
    assert not ref["converged"].all() and ref["converged"].any()      # the grid exercises both outcomes
    np.testing.assert_allclose(fast["max_residual"], ref["max_residual"], rtol=1e-6, atol=1e-12)
    for key in ELEMENT_KEYS:
        np.testing.assert_allclose(fast["elements"][key], ref["elements"][key], rtol=1e-8, atol=1e-9,
                                   err_msg=key)
    np.testing.assert_array_equal(fast["elements"]["converged"], ref["elements"]["converged"])


@pytest.mark.parametrize("wind, rpm, pitch_deg, yaw_deg", [
    (10.0, 11.44, 0.0, 0.0), (3.0, 14.0, -5.0, 0.0), (25.0, 12.1, 0.0, 10.0), (10.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 0.0, 0.0), (-5, 10.0, 0.0, 0.0), (10.0, -5.0, 0.0, 0), (5.0, 1.0, 0.0, -30.0),
])
def test_backends_agree_on_single_solve(rotor, wind, rpm, pitch_deg, yaw_deg):
    """solve() (the one-call numba fast path) gives every BEMResult field as the numpy reference."""
    pytest.importorskip("numba")
    args = (wind, rpm * math.pi / 30.0, math.radians(pitch_deg), math.radians(yaw_deg))
    ref, fast = _both(rotor, lambda: rotor.solve(*args))
    for key in ("power_w", "thrust_n", "torque_nm", "root_flap_moment_nm", "cp", "ct", "cq", "tsr"):
        a, b = getattr(ref, key), getattr(fast, key)
        if math.isnan(a) or math.isinf(a):
            assert repr(a) == repr(b), key
        else:
            assert b == pytest.approx(a, rel=1e-8, abs=1e-6), key
    for key in ("converged", "n_unconverged", "iterations", "message", "wind_m_s", "omega_rad_s",
                "pitch_rad", "yaw_rad"):
        assert getattr(fast, key) == getattr(ref, key), key
    for key in ("np_n_m", "tp_n_m", "a", "ap", "alpha_rad", "phi_rad", "cl", "cd", "loss_factor", "reynolds",
                "r_m", "azimuth_rad"):
        assert getattr(fast, key).shape == getattr(ref, key).shape, key
        np.testing.assert_allclose(getattr(fast, key), getattr(ref, key), rtol=1e-8, atol=1e-9, err_msg=key)


def test_backends_agree_on_element_solver(rotor):
    """The (blades, elements) entry point used by the unsteady model (reset / quasi-steady step)."""
    pytest.importorskip("numba")
    az = np.array([0.0, 2.0, 4.0])[:, None]
    for wind, omega, pitch in ((10.0, 1.2, 0.0), (4.0, 0.3, 0.1), (8.0, 0.0, 0.0)):
        vx, vy = rotor.inflow(wind, omega, az)
        theta = np.broadcast_to(rotor._twist + pitch, vx.shape)
        ref, fast = _both(rotor, lambda: rotor._solve_elements(vx, vy, theta, omega != 0.0))
        assert fast["iterations"] == ref["iterations"]
        np.testing.assert_array_equal(fast["converged"], ref["converged"])
        for key in ELEMENT_KEYS:
            assert fast[key].shape == vx.shape
            np.testing.assert_allclose(fast[key], ref[key], rtol=1e-8, atol=1e-9, err_msg=key)


def test_missing_numba_falls_back_to_numpy(monkeypatch, caplog):
    monkeypatch.setattr(bem, "_numba_module", None)
    monkeypatch.setitem(sys.modules, "flightwind_ros.turbine.bem_numba", None)   # import now fails
    with caplog.at_level(logging.WARNING, logger="flightwind_ros.turbine.bem"):
        rot = BladeElementMomentum.from_config(None, overrides={"shear_exponent": 0.0, "tilt_deg": 0.0})
        rot.backend = "numba"
    assert rot.backend == "numpy"
    assert "numpy reference path" in caplog.text
    assert rot.solve(10.0, 1.2, 0.0).converged


def test_backend_choice_is_validated(monkeypatch):
    monkeypatch.setenv("FLIGHTWIND_BEM_BACKEND", "numpy")
    assert BladeElementMomentum.from_config(None).backend == "numpy"
    monkeypatch.setenv("FLIGHTWIND_BEM_BACKEND", "fortran")
    with pytest.raises(ConfigError, match="FLIGHTWIND_BEM_BACKEND"):
        BladeElementMomentum.from_config(None)
    monkeypatch.delenv("FLIGHTWIND_BEM_BACKEND")
    with pytest.raises(ConfigError, match="backend"):
        BladeElementMomentum.from_config(None).backend = "cuda"


def test_numba_kernels_work_without_a_writable_cache():
    """Read-only install: numba finds no cache locator; the kernels compile uncached and still agree.

    ``NUMBA_CACHE_LOCATOR_CLASSES=ZipCacheLocator`` leaves numba only a locator that never applies to a
    plain source file, i.e. exactly the "no locator available" case of an unwritable tree and home.
    """
    pytest.importorskip("numba")
    code = ("import math\n"
            "from flightwind_ros.turbine.bem import BladeElementMomentum\n"
            "r = BladeElementMomentum.from_config(None, overrides={'shear_exponent': 0.0, 'tilt_deg': 0.0})\n"
            "assert r.backend == 'numba'\n"
            "a = r.solve(10.0, 1.2, 0.0).power_w\n"
            "r.backend = 'numpy'\n"
            "b = r.solve(10.0, 1.2, 0.0).power_w\n"
            "assert math.isclose(a, b, rel_tol=1e-8), (a, b)\n"
            "from flightwind_ros.turbine import bem_numba\n"
            "assert bem_numba.solve_points._cache.__class__.__name__ == 'NullCache'\n"
            "print('ok', a)\n")
    env = dict(os.environ, NUMBA_CACHE_LOCATOR_CLASSES="ZipCacheLocator")
    env.pop("FLIGHTWIND_BEM_BACKEND", None)
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.startswith("ok")


# ---------------------------------------------------------------- benchmark script runs on the project's Python
def test_bench_bem_runs_on_the_project_venv_when_invoked_directly():
    """``scripts/bench_bem`` used to start with ``#!/usr/bin/env python3``: the first python3 on PATH
    (system Python: no numpy, no numba). Run as shipped, with a PATH whose python3 is the system one,
    it must re-execute itself with ``.venv/bin/python`` and say which Python and backend it used."""
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    venv = os.path.join(repo, ".venv", "bin", "python")
    if not os.access(venv, os.X_OK):
        pytest.skip("no .venv in this checkout")
    want = subprocess.run([venv, "-c", "import sys; print(sys.prefix)"], capture_output=True, text=True,
                          check=True).stdout.strip()
    env = dict(os.environ, PATH="/usr/bin:/bin")
    r = subprocess.run([os.path.join(repo, "scripts", "bench_bem"), "--which", "--json"], capture_output=True,
                       text=True, env=env, cwd="/", timeout=120)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)["runtime"]
    assert info["prefix"] == want
    assert info["backend"] == bem.default_backend() == BladeElementMomentum.from_config(None).backend
    assert "BEM backend: " + info["backend"] in r.stderr and info["python"] in r.stderr
