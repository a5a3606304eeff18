"""Converter controls: IMC current loops (python-control margins on the sampled loop), the
full-model step response against that loop, DC-link loop, fast == detailed stepping."""
import math

import control
import numpy as np
import pytest

from flightwind_ros.core.errors import SimulationError
from flightwind_ros.core.params import ConfigError
from flightwind_ros.turbine import converter as conv
from flightwind_ros.turbine.grid_interface import GridInterface

RATED_W = 1173.7 * math.pi / 30.0
RATED_T = 43093.55


@pytest.fixture(scope="module")
def gi():
    return GridInterface.from_config(None)


def test_rsc_loop_bandwidth_and_phase_margin(gi):
    """Linearised (decoupled) RSC loop, exact ZOH + 1-sample delay: BW >= 100 Hz, PM > 45 deg."""
    loop, closed = conv.current_loop_discrete(gi.lr_transient, gi.p.rr, gi.p.omega_b, gi.rsc_gains, gi.ts)
    gm, pm, wcg, wcp = control.margin(loop)
    fig = conv.loop_figures(loop, closed)
    assert pm > 45.0 and fig["phase_margin_deg"] == pytest.approx(pm)
    assert 20 * math.log10(gm) > 6.0
    assert wcp / (2 * math.pi) == pytest.approx(150.0, rel=0.02)       # IMC: crossover at alpha_c
    assert fig["bandwidth_hz"] >= 100.0
    # analytic check of the IMC loop: L = alpha Ts / (z (z - 1)) -> PM = 90 deg - w_c * 1.5 Ts
    assert pm == pytest.approx(90.0 - math.degrees(wcp * 1.5 * gi.ts), abs=1.5)


def test_gsc_and_dc_link_loops(gi):
    loop, closed = conv.current_loop_discrete(gi.lf, gi.rf, gi.p.omega_b, gi.gsc_gains, gi.ts)
    fig = conv.loop_figures(loop, closed)
    assert fig["phase_margin_deg"] > 45.0 and fig["bandwidth_hz"] >= 100.0
    loop, closed = conv.dc_link_loop(gi.cdc, gi.vdc_ref, gi.dc_gains, gi.values["gsc.bandwidth_hz"], gi.p.s_base_va)
    fig = conv.loop_figures(loop, closed)
    assert fig["crossover_hz"] == pytest.approx(8.0, rel=0.1)
    assert fig["phase_margin_deg"] > 60.0


def _step_full_model(gi, axis, amplitude=0.1, samples=80):
    """Step the rotor-current reference of the full sampled model (network + both converters)."""
    gi.reset(RATED_W, 0.6 * RATED_T)
    f, g = gi._closed_loop_from(gi._sampled_at(RATED_W, False), gi.p.omega_r_pu(RATED_W))
    xi = gi._xi()
    vth = gi.grid.source_dq(0.0)
    ir_ref, if_ref = gi._refs(gi.x, gi._vt(RATED_W), 0.6 * RATED_T / gi.p.t_base_nm, False, gi._dc_pi(0, False))
    e = np.array([vth[0], vth[1], ir_ref.real, ir_ref.imag, if_ref.real, if_ref.imag])
    assert np.max(np.abs(f @ xi + g @ e - xi)) < 1e-4           # reset really is a steady state
    e[2 + axis] += amplitude
    y = []
    for _ in range(samples):
        y.append((xi[2 + axis] - (e[2 + axis] - amplitude)) / amplitude)
        xi = f @ xi + g @ e
    return np.array(y)


def _rise_time(y, ts):
    return (np.argmax(y >= 0.9) - np.argmax(y >= 0.1)) * ts


@pytest.mark.parametrize("axis", [0, 1])
def test_full_model_step_response_agrees_with_loop_bandwidth(gi, axis):
    y = _step_full_model(gi, axis)
    loop, closed = conv.current_loop_discrete(gi.lr_transient, gi.p.rr, gi.p.omega_b, gi.rsc_gains, gi.ts)
    _, y_ideal = control.step_response(closed, T=np.arange(y.size) * gi.ts)
    y_ideal = np.ravel(y_ideal)
    assert np.max(np.abs(y - y_ideal)) < 0.06
    tr = _rise_time(y, gi.ts)
    assert tr <= _rise_time(y_ideal, gi.ts) + 1.5 * gi.ts
    # first-order-equivalent bandwidth of the measured response, 0.35 / t_rise
    assert 0.35 / tr >= 100.0
    assert y[-1] == pytest.approx(1.0, abs=0.03)


def test_full_model_complex_vector_margins(gi):
    """Full network, both RSC axes broken together: positive-sequence PM > 45 deg, BW >= 100 Hz."""
    m = gi.complex_vector_loop(RATED_W, "rsc")
    assert len(m["pos_crossover_hz"]) == 1 and m["pos_crossover_hz"][0] >= 100.0
    assert m["pos_phase_margin_deg"][0] > 45.0
    assert m["pos_bandwidth_hz"] >= 100.0
    # closed loop of the full model is asymptotically stable (all sampled poles inside the unit circle)
    f, _ = gi.closed_loop_matrices(gi._key(RATED_W))
    assert np.max(np.abs(np.linalg.eigvals(f))) < 1.0


def test_voltage_limits_and_chopper():
    # 1150 V DC, SVPWM: peak phase 1150/sqrt(3) = 664 V = 0.428 of the 950 V x 2 referred rotor base
    assert conv.converter_voltage_limit_pu(1150.0, 1900.0) == pytest.approx(1150 / math.sqrt(3) / (1900 * math.sqrt(2 / 3)))
    assert conv.chopper_power_w(1265.0, 1.6, True) == pytest.approx(1265.0 ** 2 / 1.6)
    assert conv.chopper_power_w(1265.0, 1.6, False) == 0.0


def test_fast_equals_detailed():
    """The lifted step and the sample-by-sample step are the same model in the linear regime."""
    def run(fast):
        g = GridInterface.from_config(None, overrides={"sim.fast_mode": fast})
        w = 1100 * math.pi / 30
        g.reset(w, 30000.0)
        rows = []
        for k in range(60):
            tq = 30000.0 + 100.0 * k
            w += 0.01 * 0.5
            o = g.step(0.01, w, tq)
            rows.append([o["torque_em_nm"], o["p_grid_w"], o["q_grid_var"], o["v_dc_v"], o["i_rotor_pu"]])
        assert o["mode"] == ("fast" if fast else "detailed")
        return np.array(rows)
    a, b = run(True), run(False)
    assert np.allclose(a[:, 0], b[:, 0], rtol=2e-3)
    assert np.allclose(a[:, 1], b[:, 1], rtol=2e-3)
    assert np.allclose(a[:, 3], b[:, 3], atol=0.5)
    # the torque follows its ramp: electromagnetic torque within 1 % of the last reference
    assert a[-1, 0] == pytest.approx(30000.0 + 100.0 * 59, rel=0.01)


def test_speed_table_error_matches_the_cubic_interpolation_bound():
    """4-point Lagrange on a uniform grid: |e| <= (9/16) h^4 max|d4f/dw4| / 24, attained near the midpoints."""
    from flightwind_ros.turbine.grid_interface import SpeedTable

    k, h = 5.0, 0.02
    tab = SpeedTable(lambda w: np.array([math.sin(k * w), math.cos(k * w)]), h)
    w = np.linspace(0.6, 1.4, 2001)
    err = max(np.max(np.abs(tab(x) - [math.sin(k * x), math.cos(k * x)])) for x in w)
    bound = 9.0 / 16.0 * h ** 4 * k ** 4 / 24.0
    assert 0.3 * bound < err <= bound
    assert tab.max_midpoint_error <= bound


def test_speed_table_of_the_network_matrices_against_exact_discretisation():
    """Interpolated one-sample plant and lifted 10 ms closed loop vs exact expm at 20 speeds in 0.6-1.4 pu."""
    gi = GridInterface.from_config(None, overrides={"sim.speed_bin_pu": 0.02})
    rng = np.random.default_rng(3)
    worst_s = worst_l = 0.0
    for wr in rng.uniform(0.6, 1.4, 20):
        w_gen = wr * gi.p.omega_sync_mech
        s = gi._sampled_at(w_gen, False)
        ex = gi._split(gi._sampled_block(wr, False))
        worst_s = max(worst_s, float(np.max(np.abs(s.phi - ex.phi))), float(np.max(np.abs(s.gam - ex.gam))))
        f, g = gi._lifted_at(w_gen, 40)
        ex_l = gi._lifted_block(wr, 40)
        n = f.shape[0]
        worst_l = max(worst_l, float(np.max(np.abs(f - ex_l[:n, :n]))), float(np.max(np.abs(g - ex_l[:n, n:]))))
    assert worst_s < 1e-10, worst_s            # elements O(1)
    assert worst_l < 1e-9, worst_l             # elements up to ~14
    assert gi.interpolation_error() < 1e-10


def test_gsc_full_model_margin_with_filtered_voltage_feedforward():
    """The GSC's terminal-voltage feed-forward closes a loop through the grid reactance (v_t depends on
    i_f): unfiltered the full-model positive-sequence PM is below 45 deg; the 50 Hz low-pass restores it."""
    m = GridInterface.from_config(None).complex_vector_loop(RATED_W, "gsc")
    assert len(m["pos_phase_margin_deg"]) == 1 and m["pos_phase_margin_deg"][0] > 45.0, m
    assert m["pos_bandwidth_hz"] >= 100.0
    assert all(pm > 45.0 for pm in m["neg_phase_margin_deg"])
    raw = GridInterface.from_config(None, overrides={"gsc.vt_filter_hz": 0.0}).complex_vector_loop(RATED_W, "gsc")
    assert raw["pos_phase_margin_deg"][0] < 45.0


# ---------------------------------------------------------------- design rules enforced at construction
@pytest.mark.parametrize("bandwidth_hz, failing", [(20.0, "bandwidth"), (400.0, "phase margin")])
def test_slow_or_underdamped_rsc_current_loop_is_rejected(bandwidth_hz, failing):
    """rsc.bandwidth_hz 20 used to be accepted silently. The rule (>= 100 Hz, PM > 45 deg) is checked on the
    linearised sampled loop with python-control; 20 Hz fails the bandwidth, 400 Hz (IMC, 1.5-sample delay:
    PM ~ 90 - 360 f Ts 1.5) the phase margin. The error names both figures, computed here independently."""
    ref = GridInterface.from_config(None)
    gains = conv.imc_current_pi(bandwidth_hz, ref.lr_transient, ref.p.rr, ref.p.omega_b)
    loop, closed = conv.current_loop_discrete(ref.lr_transient, ref.p.rr, ref.p.omega_b, gains, ref.ts)
    gm, pm, wcg, wcp = control.margin(loop)
    bw_hz = conv.bandwidth_rad_s(closed) / (2 * math.pi)
    assert (bw_hz < 100.0) if failing == "bandwidth" else (pm <= 45.0)
    with pytest.raises(ConfigError, match="rsc.bandwidth_hz") as e:
        GridInterface.from_config(None, {"rsc.bandwidth_hz": bandwidth_hz})
    msg = str(e.value)
    assert f"bandwidth {bw_hz:.1f} Hz" in msg and f"phase margin {pm:.1f} deg" in msg, msg
    assert "dfig.yaml" in msg
    GridInterface.from_config(None, {"rsc.bandwidth_hz": 100.0})      # 100 Hz design: -3 dB 136 Hz, PM 76.5 deg


def test_controller_step_must_be_a_multiple_of_the_converter_period(gi):
    """dt = 0.0123 s is 49.2 control periods of 0.25 ms: step used to advance round(49.2) = 49 periods."""
    assert gi.check_step(0.01) == 40
    with pytest.raises(ConfigError, match=r"controller.dt_s.*0.0123.*integer multiple.*0.00025"):
        gi.check_step(0.0123)
    with pytest.raises(ConfigError, match="integer multiple"):
        gi.check_step(0.0001)                                   # less than one period
    g = GridInterface.from_config(None)
    w = 1173.7 * math.pi / 30
    g.reset(w, 43093.55)
    with pytest.raises(SimulationError, match=r"dt_s = 0.0123.*not an integer multiple.*0.00025"):
        g.step(0.0123, w, 43093.55)
    t0 = g.t
    g.step(0.0125, w, 43093.55)                                 # 50 periods: fine, advances exactly 12.5 ms
    assert g.t - t0 == pytest.approx(0.0125, abs=1e-12)


def test_tune_grid_prints_a_verdict_per_loop(capsys):
    from flightwind_ros.cli import main
    from flightwind_ros.turbine.electrical_cli import tune_grid

    r = tune_grid(None, bench=False)
    for name in ("rsc", "gsc"):
        v = r["loops"][name]["verdict"]
        assert v["pass"] and r["loops"][name]["bandwidth_hz"] >= 100.0 and r["loops"][name]["phase_margin_deg"] > 45.0
        assert r["loops"][name]["full_model_pos_verdict"]["pass"]
    assert r["loops"]["dc_link"]["verdict"]["pass"]
    rsc = r["loops"]["rsc"]
    # the low negative-sequence margin sits at the stator natural-flux resonance, a stable closed-loop pole
    # near -f_s (50 Hz), below the 50 Hz synchronous frequency (the rotor-speed-dependent natural-flux mode)
    assert min(rsc["full_model_neg_phase_margin_deg"]) < 45.0
    assert rsc["full_model_least_damped_pole_hz"] == pytest.approx(rsc["full_model_neg_crossover_hz"][0], abs=1.0)
    assert 45.0 < rsc["full_model_least_damped_pole_hz"] < 50.0 and rsc["full_model_closed_loop_stable"]
    assert rsc["full_model_neg_min_return_difference"] == pytest.approx(
        2 * math.sin(math.radians(min(rsc["full_model_neg_phase_margin_deg"])) / 2), abs=0.05)
    assert main(["tune", "grid", "--no-bench"]) == 0
    out = capsys.readouterr().out
    assert out.count("PASS") >= 3 and "FAIL" not in out
    assert "natural-flux" in out and "not the current-loop margin" in out


@pytest.mark.parametrize("sample_rate_hz", [2000.0, 4000.0])
@pytest.mark.parametrize("bandwidth_hz", [20.0, 150.0, 400.0, 600.0])   # 400/600 Hz at 2 kHz: unstable loops
def test_sampled_loop_figures_equal_python_control(gi, bandwidth_hz, sample_rate_hz):
    """GridInterface checks its RSC loop with ``sampled_current_loop_figures`` (the exact frequency response in
    numpy, so the grid_interface node starts without importing python-control): the same figures as
    python-control's margin / bandwidth of ``current_loop_discrete``, stable and unstable designs alike."""
    for l_pu, r_pu in ((gi.lr_transient, gi.p.rr), (gi.lf, gi.rf)):
        gains = conv.imc_current_pi(bandwidth_hz, l_pu, r_pu, gi.p.omega_b)
        ts = 1.0 / sample_rate_hz
        ref = conv.loop_figures(*conv.current_loop_discrete(l_pu, r_pu, gi.p.omega_b, gains, ts))
        ours = conv.sampled_current_loop_figures(l_pu, r_pu, gi.p.omega_b, gains, ts)
        assert ours == pytest.approx(ref, rel=1e-6, abs=1e-9)
