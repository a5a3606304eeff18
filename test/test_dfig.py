"""DFIG dq model against the equivalent circuit, the induction-machine torque formula,
power conservation, the NREL 5-MW rated point, and bad parameter files."""
import math

import numpy as np
import pytest
import scipy.linalg

from flightwind_ros.core.params import ConfigError
from flightwind_ros.turbine.dfig import (DFIG, DFIG_SCHEMA, DFIGParameters, operating_point,
                                         resistance_at_temperature)
from flightwind_ros.turbine.grid_interface import GridInterface

P = DFIGParameters.default()
RATED_W = 1173.7 * math.pi / 30.0
RATED_T = 43093.55


def simulate_dq(omega_r_pu, u, t_end=3.0, h=1e-3, x0=None, reduced=False):
    """Time-step the dq model with exact discretisation (held inputs) and return the final state."""
    d = DFIG(P)
    a, b = d.state_space(omega_r_pu)
    n = a.shape[0]
    big = np.zeros((n + b.shape[1], n + b.shape[1]))
    big[:n, :n], big[:n, n:] = a, b
    e = scipy.linalg.expm(big * h)
    phi, gam = e[:n, :n], e[:n, n:]
    x = np.zeros(n) if x0 is None else x0
    for _ in range(int(round(t_end / h))):
        x = phi @ x + gam @ u
    return x


@pytest.mark.parametrize("slip,torque_pu,q_pu", [
    (0.30, -0.25, 0.0),        # sub-synchronous, low wind (~700 rpm)
    (0.10, -0.55, 0.1),        # sub-synchronous, absorbing vars
    (-0.05, -0.75, -0.2),      # just super-synchronous, delivering vars
    (-0.1737, -0.9025, 0.0),   # NREL rated point, 1173.7 rpm
    (-0.25, -1.0, 0.0),
])
def test_dq_steady_state_matches_equivalent_circuit(slip, torque_pu, q_pu):
    op = operating_point(P, slip, torque_pu, q_pu)
    u = np.array([1.0, 0.0, op["v_r"].real, op["v_r"].imag])
    x = simulate_dq(1.0 - slip, u)           # from zero currents: the transients must die out
    out = DFIG(P).outputs(x, 1.0 + 0j)
    assert out["torque_pu"] == pytest.approx(op["torque_pu"], rel=1e-6, abs=1e-8)
    assert out["p_s_pu"] == pytest.approx(op["p_s_pu"], rel=1e-6, abs=1e-8)
    assert out["q_s_pu"] == pytest.approx(op["q_s_pu"], abs=1e-6)
    assert out["torque_pu"] == pytest.approx(torque_pu, rel=1e-8)    # the circuit solved for that torque
    assert out["q_s_pu"] == pytest.approx(q_pu, abs=1e-8)


@pytest.mark.parametrize("slip", [0.5, 0.1, 0.02, -0.02, -0.1])
def test_shorted_rotor_torque_matches_thevenin_formula(slip):
    """v_r = 0: squirrel-cage behaviour, T = V_th^2 (R_r/s) / ((R_th + R_r/s)^2 + (X_th + X_lr)^2) / w_s."""
    x = simulate_dq(1.0 - slip, np.array([1.0, 0.0, 0.0, 0.0]), t_end=4.0)
    te = DFIG(P).outputs(x, 1.0 + 0j)["torque_pu"]
    zth = (1j * P.lm) * (P.rs + 1j * P.lls) / (P.rs + 1j * (P.lls + P.lm))
    vth = abs(1j * P.lm / (P.rs + 1j * (P.lls + P.lm)))
    t_formula = vth ** 2 * (P.rr / slip) / ((zth.real + P.rr / slip) ** 2 + (zth.imag + P.llr) ** 2)
    assert te == pytest.approx(t_formula, rel=1e-6)


@pytest.mark.parametrize("slip", [0.25, -0.1737])
def test_power_balance_and_rotor_power_is_slip_times_stator_power(slip):
    op = operating_point(P, slip, -0.8, 0.0)
    # conservation: electrical in (stator + rotor) = mechanical + copper losses (motor convention)
    assert op["p_s_pu"] + op["p_r_pu"] == pytest.approx(op["p_mech_pu"] + op["p_cu_pu"], abs=1e-10)
    # rotor power = -s x air-gap power + rotor copper loss, i.e. ~ -s x stator power
    p_ag = op["torque_pu"]
    assert op["p_r_pu"] == pytest.approx(-slip * p_ag + P.rr * abs(op["i_r"]) ** 2, abs=1e-10)
    assert op["p_r_pu"] == pytest.approx(-slip * op["p_s_pu"], rel=0.12)


def test_temperature_correction():
    assert resistance_at_temperature(0.018, 85.0, 20.0, 0.00393) == pytest.approx(0.018 * (1 + 0.00393 * 65))
    v = DFIG_SCHEMA.defaults()
    v["dfig.winding_temp_c"] = 20.0
    cold = DFIGParameters.from_flat(v)
    assert cold.rr == pytest.approx(0.016) and P.rr == pytest.approx(0.016 * (1 + 0.00393 * 65))
    # hotter rotor -> more slip for the same torque with a shorted rotor (classic induction-machine fact)
    assert P.rr / cold.rr == pytest.approx(1.2555, rel=1e-4)


def test_reduced_order_matches_in_steady_state_but_misses_dip_transient():
    d = DFIG(P)
    slip = -0.1737
    op = operating_point(P, slip, -0.9, 0.0)
    ur = np.array([1.0, 0.0, op["v_r"].real, op["v_r"].imag])
    ar, br, s, t = d.reduced_state_space(1.0 - slip)
    ir = np.linalg.solve(ar, -br @ ur)
    assert ir == pytest.approx([op["i_r"].real, op["i_r"].imag], rel=1e-9)
    # 80 % stator-voltage step with the rotor voltage held: full model shows the natural-flux over-current
    x0 = np.array([op["i_s"].real, op["i_s"].imag, op["i_r"].real, op["i_r"].imag])
    ud = ur.copy()
    ud[0] = 0.2
    a, b = d.state_space(1.0 - slip)
    h = 5e-4
    phi = scipy.linalg.expm(np.block([[a, b], [np.zeros((4, 8))]]) * h)
    phir = scipy.linalg.expm(np.block([[ar, br], [np.zeros((4, 6))]]) * h)
    x, xr = x0.copy(), x0[2:].copy()
    gap_early = 0.0
    for k in range(8000):
        x = phi[:4, :4] @ x + phi[:4, 4:] @ ud
        xr = phir[:2, :2] @ xr + phir[:2, 2:] @ ud
        if k * h < 0.1:
            gap_early = max(gap_early, abs(complex(x[2], x[3]) - complex(xr[0], xr[1])))
    # the stator natural flux (0.8 pu, 50 Hz in the rotor-current magnitude) is missing from the reduced model
    assert gap_early > 1.0
    # ... and once it has decayed both models agree
    assert complex(x[2], x[3]) == pytest.approx(complex(xr[0], xr[1]), rel=1e-3)


def test_rated_nrel_torque_within_converter_rating():
    gi = GridInterface.from_config(None)
    op = gi.rated_point()
    assert op["torque_pu"] * P.t_base_nm == pytest.approx(-RATED_T)
    assert abs(op["i_r"]) < gi.ir_lim                    # rotor current within the RSC rating
    assert abs(op["v_r"]) < gi._vr_max()                 # rotor voltage within what 1150 V can make
    assert abs(op["i_s"]) <= 1.0                          # stator within its rating
    out = gi.reset(RATED_W, RATED_T)
    assert out["torque_em_nm"] == pytest.approx(RATED_T, rel=1e-6)
    assert out["p_grid_w"] == pytest.approx(0.944 * RATED_T * RATED_W, rel=1e-3)   # NREL 94.4 % -> 5.0 MW
    assert out["p_grid_w"] == pytest.approx(5.0e6, rel=0.005)


@pytest.mark.parametrize("rpm,torque", [(800.0, 2.332287 * (800 * math.pi / 30) ** 2), (1173.7, RATED_T)])
def test_grid_interface_power_balance(rpm, torque):
    """Dynamic model in steady state: P_terminal = P_mech - copper losses; P_rotor ~ -s P_stator."""
    gi = GridInterface.from_config(None, overrides={"dfig.rated_efficiency": 0.0})
    w = rpm * math.pi / 30
    gi.reset(w, torque)
    for _ in range(20):
        out = gi.step(0.01, w, torque)
    x = gi.x
    cu = (P.rs * (x[0] ** 2 + x[1] ** 2) + P.rr * (x[2] ** 2 + x[3] ** 2) + gi.rf * (x[4] ** 2 + x[5] ** 2))
    p_term = out["p_stator_w"] + out["p_gsc_w"]
    assert p_term == pytest.approx(out["p_mech_w"] - cu * P.s_base_va, rel=1e-5)
    assert out["p_grid_w"] == pytest.approx(p_term)
    # ~ -s P_s; the difference is the stator and rotor copper loss (exact identity in test above)
    assert out["p_rotor_w"] == pytest.approx(-out["slip"] * out["p_stator_w"], rel=0.15)
    assert out["v_dc_v"] == pytest.approx(1150.0, abs=0.5)


@pytest.mark.parametrize("key,value,match", [
    ("dfig.rs_pu", -0.01, "dfig.rs_pu"),
    ("dfig.lm_pu", 0.6, "magnetising"),
    ("dfig.pole_pairs", 2.5, "dfig.pole_pairs"),
    ("dfig.rated_speed_rpm", 2500.0, "slip"),
    ("dfig.rs", 0.01, "unknown parameter"),
    ("rsc.bandwidth_hz", 600.0, "sample_rate"),
    ("crowbar.on_current_pu", 3.0, "crowbar.on_current_pu"),
    ("lvrt.curve_time_s", [0.0, 3.0, 1.0], "increasing"),
    ("lvrt.law", "magic", "lvrt.law"),
])
def test_bad_parameter_files(tmp_path, key, value, match):
    from flightwind_ros.core.params import nest, write_ros_params

    path = tmp_path / "bad.yaml"
    write_ros_params(path, {key: value})
    with pytest.raises(ConfigError, match=match) as err:
        GridInterface.from_config(path)
    assert "bad.yaml" in str(err.value)
    assert nest({key: value})


def test_bad_yaml_syntax(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("/**:\n  ros__parameters:\n    dfig: {rs_pu: [1,\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        GridInterface.from_config(path)


def test_efficiency_above_copper_limit_rejected():
    with pytest.raises(ConfigError, match="dfig.rated_efficiency"):
        GridInterface({"dfig.rated_efficiency": 0.99})
