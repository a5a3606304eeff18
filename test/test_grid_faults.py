"""Grid, generator and converter faults of the averaged DFIG model, and the protection acting on them.

The independent facts: the symmetrical-component (Fortescue) equations and Bollen's dip types; the DFIG's
sequence equivalent circuit (negative sequence at slip 2 - s); the exact response of a linear system to a
rotating input (numerical ODE reference); the DC-link energy balance; the relays' configured thresholds and
delays; the turbine seed's stator short circuit (5.2 s for 0.1 s, protection action 23 ms model / 24.3 ms
measured).
"""
import cmath
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flightwind_ros.core.faults import FaultCatalogue, FaultTimeline, faults_section
from flightwind_ros.core.params import ConfigError
from flightwind_ros.turbine import symmetrical_components as sc
from flightwind_ros.turbine.electrical_faults import ELECTRICAL_FAULT_KINDS
from flightwind_ros.turbine.grid_interface import GridInterface
from flightwind_ros.turbine.protection import DefiniteTimeRelay, FrequencyMeter

CAT = FaultCatalogue("turbine", ELECTRICAL_FAULT_KINDS)
DT = 0.01                       # the turbine controller step (s); 40 converter control samples


def rated(gi):
    return gi.values["dfig.rated_speed_rpm"] * math.pi / 30.0, gi.values["dfig.rated_torque_nm"]


def run(faults, t_end, overrides=None, trace=True, grid=None):
    """Run the electrical model at rated speed and torque with these faults; returns (gi, outputs)."""
    gi = grid or GridInterface.from_config(None, overrides)
    w, tq = rated(gi)
    gi.reset(w, tq)
    gi.set_faults(CAT.parse(faults), FaultTimeline("grid_interface"))
    gi.record_trace = trace
    outs = []
    for k in range(int(round(t_end / DT))):
        outs.append(gi.step(DT, w, tq, k * DT))
    return gi, outs


def trace_window(gi, t0, t1):
    tr = gi.trace
    t = np.array([r[0] for r in tr])
    sel = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
    cols = {name: np.array([r[i] for r in tr])[sel]
            for i, name in enumerate(("t", "vt", "i_s", "i_r", "i_f", "te_nm", "vdc", "crowbar", "theta", "p_dc"))}
    return cols


def sequences_of(x, t, omega):
    """(positive, negative) parts of a dq signal x = P + N e^{-j 2 w t} over whole 10 ms periods."""
    rot = np.exp(2j * omega * t)
    return x.mean(), (x * rot).mean()


# ----------------------------------------------------------------------------- catalogue and components
def test_catalogue_validates_parameters():
    sched = CAT.parse([{"kind": "single_phase_ground_dip", "start_s": 1.0, "phase": "b", "retained_pu": 0.3}])
    assert sched.faults[0]["phase"] == "b" and sched.faults[0]["retained_pu"] == 0.3
    with pytest.raises(ConfigError, match=r"faults\[0\]\.retained_pu"):
        CAT.parse([{"kind": "phase_phase_dip", "retained_pu": 1.5}])
    with pytest.raises(ConfigError, match=r"faults\[0\]\.leg"):
        CAT.parse([{"kind": "igbt_open", "leg": "d"}])
    assert {k.name for k in ELECTRICAL_FAULT_KINDS} >= {
        "three_phase_dip", "single_phase_ground_dip", "phase_phase_dip", "stator_short_circuit", "frequency_step",
        "frequency_ramp", "phase_jump", "islanding", "igbt_short", "igbt_open", "dc_capacitor_degradation",
        "converter_trip"}


@pytest.mark.parametrize("v", [0.0, 0.3, 0.8])
def test_bollen_dip_sequences(v):
    """Type B: V1 = (2+V)/3, V2 = V0 = (V-1)/3; type C: V1 = (1+V)/2, V2 = (1-V)/2 (Bollen 2000, sec. 4.4);
    the faulted phase keeps V; another faulted phase only turns V2 by 120 deg."""
    b = sc.sequences(sc.dip_phases("B", v))
    assert b == pytest.approx([(v - 1) / 3, (2 + v) / 3, (v - 1) / 3], abs=1e-12)
    c = sc.sequences(sc.dip_phases("C", v))
    assert c == pytest.approx([0.0, (1 + v) / 2, (1 - v) / 2], abs=1e-12)
    assert abs(sc.dip_phases("B", v, "b")[1]) == pytest.approx(v, abs=1e-12)
    for kind, which in (("single_phase_ground_dip", "c"), ("phase_phase_dip", "ab")):
        v1, v2 = sc.fault_sequences(kind, v, which)
        v1a, v2a = sc.fault_sequences(kind, v, "a" if kind == "single_phase_ground_dip" else "bc")
        assert v1 == pytest.approx(v1a, abs=1e-12) and abs(v2) == pytest.approx(abs(v2a), abs=1e-12)
    assert np.allclose(sc.phases(sc.sequences([1, 2j, -0.5])), [1, 2j, -0.5])
    assert abs(sc.fault_sequences("three_phase_dip", v)[1]) < 1e-12


def test_dq_image_reproduces_phase_voltages():
    """V1 + conj(V2) e^{-j2wt} in the +w frame gives back the phase voltages without their zero sequence."""
    w = 2 * math.pi * 50
    v1, v2 = sc.fault_sequences("phase_phase_dip", 0.2, "bc")
    ph = sc.phases([0.0, v1, v2])
    for t in np.linspace(0.0, 0.02, 7):
        inst = sc.phase_voltages_from_dq(sc.dq_phasor(v1, v2, w, t), w, t)
        ref = [(p * cmath.exp(1j * w * t)).real for p in ph]
        assert inst == pytest.approx(ref, abs=1e-12)


def test_negative_sequence_stepping_error():
    """One control sample driven by a 100 Hz (in dq) negative sequence: the exact rotating-input matrix
    against a fine ODE reference, and what the zero-order hold of the previous scheme would cost."""
    gi = GridInterface.from_config(None)
    wr = gi.p.omega_r_pu(rated(gi)[0])
    a, b, _, _ = gi.continuous_model(wr)
    ts, wb = gi.ts, gi.p.omega_b
    n0 = 0.2 * cmath.exp(0.7j)
    x0 = np.zeros(6)

    def rhs(t, x):
        n = n0 * cmath.exp(-2j * wb * t)
        return a @ x + b[:, 0:2] @ np.array([n.real, n.imag])

    ref = solve_ivp(rhs, (0.0, ts), x0, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
    g_rot = gi._rotating_source_block(wr, False)
    exact = g_rot @ np.array([n0.real, n0.imag])
    zoh = gi._split(gi._sampled_block(wr, False)).gam[:, 0:2] @ np.array([n0.real, n0.imag])
    scale = np.max(np.abs(ref))
    err_exact = np.max(np.abs(exact - ref)) / scale
    err_zoh = np.max(np.abs(zoh - ref)) / scale
    assert err_exact < 1e-8
    assert err_zoh > 0.05          # the hold lags the 100 Hz input by half a sample: ~8 % of the increment


# ----------------------------------------------------------------------------- unbalanced dips
def _hand_sequence_currents(gi, w_gen, v_p, v_n, r_rotor):
    """Stator currents of the passive machine (rotor shorted through r_rotor) from the sequence circuits:
    positive sequence at slip s, negative at slip 2 - s (dq components at 0 and -2w)."""
    p = gi.p
    s = 1.0 - p.omega_r_pu(w_gen)
    mp = np.array([[p.rs + 1j * p.ls, 1j * p.lm], [1j * s * p.lm, r_rotor + 1j * s * p.lr]])
    mn = np.array([[p.rs - 1j * p.ls, -1j * p.lm], [-1j * (2 - s) * p.lm, r_rotor - 1j * (2 - s) * p.lr]])
    return np.linalg.solve(mp, [v_p, 0.0])[0], np.linalg.solve(mn, [v_n, 0.0])[0]


def _torque_sequences(gi, v_p, v_n, i_p, i_n):
    """Mean torque and 2x-frequency ripple amplitude (N m) from the sequence fluxes and currents:
    psi_P = (v_P - Rs i_P)/j, psi_N = j (v_N - Rs i_N); T = -Im(conj(psi) i)."""
    p = gi.p
    psi_p = (v_p - p.rs * i_p) / 1j
    psi_n = 1j * (v_n - p.rs * i_n)
    mean = -(np.conj(psi_p) * i_p + np.conj(psi_n) * i_n).imag * p.t_base_nm
    ripple = abs(np.conj(psi_p) * i_n - psi_n * np.conj(i_p)) * p.t_base_nm
    return mean, ripple


@pytest.mark.parametrize("kind,extra", [("single_phase_ground_dip", {"phase": "a"}),
                                        ("phase_phase_dip", {"phases": "bc"})])
def test_unbalanced_dip_passive_rotor_matches_sequence_circuits(kind, extra):
    """RSC blocked (rotor in the crowbar): the machine is a passive induction machine and its negative-sequence
    current and 2x grid-frequency torque ripple follow the hand calculation from the sequence circuits."""
    faults = [{"kind": kind, "start_s": 0.5, "retained_pu": 0.5, **extra},
              {"kind": "converter_trip", "start_s": 0.5, "converters": "rsc"}]
    gi, outs = run(faults, 1.4)
    assert not outs[-1]["tripped"]
    tr = trace_window(gi, 1.2, 1.4)                        # 20 periods of 100 Hz, transients decayed
    wb = gi.p.omega_b
    v_p, v_n = sequences_of(tr["vt"], tr["t"], wb)
    i_p, i_n = sequences_of(tr["i_s"], tr["t"], wb)
    h_p, h_n = _hand_sequence_currents(gi, rated(gi)[0], v_p, v_n, gi.p.rr + gi.r_cb)
    assert abs(v_n) > 0.05
    assert abs(i_n) == pytest.approx(abs(h_n), rel=0.01)
    assert abs(i_p) == pytest.approx(abs(h_p), rel=0.01)
    mean_h, ripple_h = _torque_sequences(gi, v_p, v_n, h_p, h_n)
    ripple_sim = 2 * abs(sequences_of(tr["te_nm"], tr["t"], wb)[1])
    assert ripple_sim == pytest.approx(ripple_h, rel=0.02)
    assert tr["te_nm"].mean() == pytest.approx(mean_h, rel=0.01)


def test_unbalanced_dip_controlled_rotor():
    """Normal control: the negative sequence appears in the stator current as the stator's sequence equation
    says (given the measured negative-sequence rotor current), with a torque ripple at 100 Hz."""
    gi, outs = run([{"kind": "single_phase_ground_dip", "start_s": 0.5, "retained_pu": 0.5}], 1.4)
    assert not outs[-1]["tripped"]
    tr = trace_window(gi, 1.2, 1.4)
    p, wb = gi.p, gi.p.omega_b
    v_n = sequences_of(tr["vt"], tr["t"], wb)[1]
    i_n = sequences_of(tr["i_s"], tr["t"], wb)[1]
    ir_n = sequences_of(tr["i_r"], tr["t"], wb)[1]
    # stator, -2w component in dq: v_N = (Rs - j Ls) i_sN - j Lm i_rN
    assert abs(i_n) > 0.05
    assert abs(i_n) == pytest.approx(abs((v_n + 1j * p.lm * ir_n) / (p.rs - 1j * p.ls)), rel=0.02)
    ripple = 2 * abs(sequences_of(tr["te_nm"], tr["t"], wb)[1])
    assert ripple > 0.1 * gi.values["dfig.rated_torque_nm"]


def test_balanced_dip_has_no_negative_sequence():
    gi, outs = run([{"kind": "three_phase_dip", "start_s": 0.5, "retained_pu": 0.5}], 1.4)
    tr = trace_window(gi, 1.2, 1.4)
    wb = gi.p.omega_b
    assert abs(sequences_of(tr["vt"], tr["t"], wb)[1]) < 1e-6
    assert abs(sequences_of(tr["i_s"], tr["t"], wb)[1]) < 1e-5
    assert 2 * abs(sequences_of(tr["te_nm"], tr["t"], wb)[1]) < 1.0          # N m, of 43 kN m


def test_grid_dip_keys_equal_three_phase_dip_fault():
    """The scenario keys grid.dip.* and a three_phase_dip fault are the same dip (step-aligned start)."""
    dip = {"grid.dip.enabled": True, "grid.dip.start_s": 0.5, "grid.dip.residual_pu": 0.4,
           "grid.dip.duration_s": 0.2, "grid.dip.recovery_s": 0.3}
    _, legacy = run([], 1.5, dip, trace=False)
    _, fault = run([{"kind": "three_phase_dip", "start_s": 0.5, "duration_s": 0.2, "retained_pu": 0.4,
                     "recovery_s": 0.3}], 1.5, trace=False)
    for a, b in zip(legacy, fault):
        for k in ("torque_em_nm", "v_grid_pu", "i_rotor_pu", "v_dc_v", "i_q_pu"):
            assert a[k] == pytest.approx(b[k], rel=1e-9, abs=1e-9), k


def test_grid_freq_keys_equal_frequency_ramp_fault():
    """grid.freq.* and a frequency_ramp fault are the same event."""
    ev = {"grid.freq.enabled": True, "grid.freq.start_s": 0.5, "grid.freq.delta_hz": -1.0,
          "grid.freq.rocof_hz_per_s": 2.0}
    _, legacy = run([], 1.2, ev, trace=False)
    _, fault = run([{"kind": "frequency_ramp", "start_s": 0.5, "delta_hz": -1.0, "rocof_hz_per_s": 2.0}], 1.2,
                   trace=False)
    for a, b in zip(legacy, fault):
        for k in ("torque_em_nm", "v_grid_pu", "i_rotor_pu", "v_dc_v", "frequency_hz"):
            assert a[k] == pytest.approx(b[k], rel=1e-9, abs=1e-9), k
    assert fault[-1]["frequency_hz"] == pytest.approx(49.0, abs=2e-3)


# ----------------------------------------------------------------------------- the seed's short circuit
@pytest.mark.parametrize("delay_s", [0.023, 0.012])
def test_seed_stator_short_circuit(delay_s):
    """The seed's case: bolted short circuit at the stator terminals at 5.2 s for 0.1 s. The crowbar fires on
    the rotor over-current within a sample of its threshold crossing; the stator differential relay detects
    the fault current at the first sample and opens the breaker after its delay (+ at most one control
    sample): 23 ms by default, against the seed's 23 ms model / 24.3 ms measured."""
    gi, outs = run([{"kind": "stator_short_circuit", "start_s": 5.2, "duration_s": 0.1, "impedance_pu": 0.0}],
                   5.4, {"protection.differential_delay_s": delay_s})
    label = "stator_short_circuit#0"
    tl = gi.timeline
    t_inj = tl.first(label, "injected").t_s
    assert t_inj == pytest.approx(5.2)
    rows = {r["protection"]: r for r in gi.protection_rows()}
    diff = rows["stator_differential"]
    assert diff["passed"] and diff["detection_time_s"] == pytest.approx(0.0, abs=gi.ts)
    assert delay_s - 1e-9 <= diff["action_time_s"] <= diff["detection_time_s"] + delay_s + gi.ts + 1e-9
    if delay_s == 0.023:
        assert abs(diff["action_time_s"] - 0.023) <= gi.ts            # the seed's model figure
        assert abs(diff["action_time_s"] - 0.0243) < 0.0243 * 0.06    # and the measured one within 6 %
    cb = rows["crowbar"]
    assert cb["passed"] and cb["action_time_s"] < 0.005
    assert all(r["passed"] for r in rows.values())
    # recorded quantities: rotor current above the crowbar threshold, DC link charged by the fault, trip
    tr = trace_window(gi, 5.2, 5.2 + delay_s)
    assert np.max(np.abs(tr["i_r"])) > gi.values["crowbar.on_current_pu"]
    assert np.max(tr["vdc"]) > gi.vdc_ref
    assert tr["crowbar"].any()
    assert outs[-1]["tripped"] and "stator differential" in gi.trip_reason
    sec = faults_section(gi.faults, tl, gi.protection_rows())
    assert sec["all_passed"]


# ----------------------------------------------------------------------------- frequency, phase, islanding
def test_frequency_ramp_trips_underfrequency():
    """f = 50 - 2 (t - 1) Hz: the window-mean meter (0.1 s) crosses 47.5 Hz w/2 = 0.05 s after the source does,
    at 2.30 s (measured 2.294 s: the terminal voltage's angle to the source drifts a little as the operating
    point follows the frequency); the relay acts its 0.1 s delay later."""
    gi, outs = run([{"kind": "frequency_ramp", "start_s": 1.0, "delta_hz": -3.0, "rocof_hz_per_s": 2.0}], 2.6,
                   trace=False)
    rows = {r["protection"]: r for r in gi.protection_rows()}
    uf = rows["underfrequency"]
    assert uf["t_detected_s"] == pytest.approx(2.30, abs=0.01)
    assert uf["t_acted_s"] - uf["t_detected_s"] == pytest.approx(0.1, abs=gi.ts + 1e-9)
    assert uf["passed"] and outs[-1]["tripped"]


def test_frequency_step_is_measured_and_rides_through():
    gi, outs = run([{"kind": "frequency_step", "start_s": 0.5, "delta_hz": 0.5}], 1.5, trace=False)
    assert outs[-1]["frequency_hz"] == pytest.approx(50.5, abs=2e-3)
    assert not outs[-1]["tripped"] and not gi.protection_rows()


def test_phase_jump_turns_the_terminal_voltage():
    gi, outs = run([{"kind": "phase_jump", "start_s": 0.5, "angle_deg": 20.0}], 1.2)
    tr = trace_window(gi, 0.45, 1.2)
    ang = np.degrees(np.angle(tr["vt"]))
    assert ang[-1] - ang[0] == pytest.approx(20.0, abs=0.5)
    assert not outs[-1]["tripped"]


def test_islanding_trips_on_overvoltage():
    """Loss of mains with a 0.5 pu local load: the rotor-current control keeps ~1 pu power flowing, so the
    voltage rises towards sqrt(P R) = 1.4 pu and the over-voltage relay trips within 2 s."""
    gi, outs = run([{"kind": "islanding", "start_s": 0.5, "local_load_pu": 0.5}], 1.0, trace=False)
    rows = gi.protection_rows()
    isl = [r for r in rows if r["requirement"].startswith("loss of mains")]
    assert len(isl) == 1 and isl[0]["passed"] and isl[0]["protection"] == "overvoltage"
    assert isl[0]["action_time_s"] < 0.2
    assert outs[-1]["tripped"]


# ----------------------------------------------------------------------------- converter faults
def _rotor_phase_current(gi, t0, t1, leg=0):
    tr = trace_window(gi, t0, t1)
    i = (tr["i_r"] * np.exp(1j * tr["theta"]) * cmath.exp(-2j * math.pi * leg / 3)).real
    return i


@pytest.mark.parametrize("kind,device,sign", [("igbt_short", "upper", 1), ("igbt_short", "lower", -1),
                                              ("igbt_open", "upper", -1), ("igbt_open", "lower", 1)])
def test_igbt_fault_gives_dc_offset_of_its_polarity(kind, device, sign):
    """A shorted device clamps its leg to its own rail (current pushed towards that polarity); an open one
    cannot carry its polarity (the other device's diode conducts): the rotor phase current of that leg gets
    a DC offset of the matching sign, which the healthy converter does not have."""
    gi = GridInterface.from_config(None)
    period = 1.0 / (abs(1.0 - gi.p.omega_r_pu(rated(gi)[0])) * gi.p.f_hz)            # slip period, s
    t1 = 0.6 + 3 * period
    gi0, _ = run([], t1 + 0.01, {"sim.fast_mode": False})
    healthy = _rotor_phase_current(gi0, 0.6, t1)
    gi, _ = run([{"kind": kind, "start_s": 0.2, "leg": "a", "device": device}], t1 + 0.01)
    faulty = _rotor_phase_current(gi, 0.6, t1)
    amp = 0.5 * (healthy.max() - healthy.min())
    assert abs(healthy.mean()) < 0.01 * amp
    assert sign * faulty.mean() > 0.1 * amp


@pytest.mark.parametrize("device,kind", [("upper", "short"), ("lower", "short"), ("upper", "open"),
                                         ("lower", "open")])
def test_switched_device_fault_matches_the_averaged_leg_rule(device, kind):
    """The switched bridge (pwm_converter.py) with one device shorted or stuck open: per control interval the
    faulted leg's mean pole voltage is the averaged model's rule (own rail for a short; the other rail while
    the current needs an open device; the healthy SVPWM pole otherwise); the other legs are untouched."""
    from flightwind_ros.turbine.pwm_converter import PWMSettings, leg_references, modulate_open_loop

    st = PWMSettings.from_values()
    v_dc, f0 = 1150.0, 8.7                                   # rotor (slip) frequency at rated speed, Hz

    def ref(t):
        return 0.8 * v_dc / math.sqrt(3) * cmath.exp(2j * math.pi * f0 * np.asarray(t))

    def cur(t):
        return cmath.exp(2j * math.pi * f0 * t - 0.6j)       # lagging the voltage
    duration = 4 * st.interval_s * round(1.0 / (f0 * 4 * st.interval_s))
    _, healthy = modulate_open_loop(ref, v_dc, duration, st, cur)
    _, faulty = modulate_open_loop(ref, v_dc, duration, st, cur, device_fault=(0, device, kind))
    n = st.steps
    k_int = healthy.shape[1] // n
    mean_h = healthy[:, :k_int * n].reshape(3, k_int, n).mean(axis=2)
    mean_f = faulty[:, :k_int * n].reshape(3, k_int, n).mean(axis=2)
    assert np.allclose(mean_f[1:], mean_h[1:])
    i_a = np.array([leg_references(cur(k * st.interval_s), 2.0)[0] for k in range(k_int)])
    rail = 1.0 if device == "upper" else 0.0
    if kind == "short":
        expect = np.full(k_int, rail)
    else:
        needs = i_a > 0 if device == "upper" else i_a < 0
        expect = np.where(needs, 1.0 - rail, mean_h[0])
    assert np.allclose(mean_f[0], expect, atol=1e-12)
    assert abs(mean_f[0].mean() - mean_h[0].mean()) > 0.05    # a DC offset of the leg's pole voltage


def test_dc_capacitor_degradation_speeds_the_dc_link():
    """GSC blocked: the rotor power charges the DC link, C f V dV/dt = P_r, so the chopper threshold is
    reached after C f (V_on^2 - V_0^2) / (2 P_r); a degraded capacitor (f = 0.25) gets there 4x sooner."""
    times = {}
    for f in (1.0, 0.25):                                     # the degraded case last: ``expect`` is its own
        faults = [{"kind": "converter_trip", "start_s": 0.5, "converters": "gsc"}]
        if f < 1:
            faults.append({"kind": "dc_capacitor_degradation", "start_s": 0.0, "capacitance_factor": f})
        gi, outs = run(faults, 0.6)
        p_r = outs[49]["p_rotor_w"]              # power out of the rotor into the DC link before the trip (> 0)
        chop = gi.timeline.first("converter_trip#0", "protection")
        assert chop is not None and chop.detail.startswith("dc_chopper")
        v_on = gi.values["chopper.on_v"]
        expect = gi.cdc * f * (v_on ** 2 - gi.vdc_ref ** 2) / (2 * p_r)
        times[f] = chop.t_s - 0.5
        # the GSC current takes ~1 ms to reach zero, during which it still drains a little
        assert times[f] == pytest.approx(expect, abs=1.5e-3 + 0.1 * expect)
    # the difference cancels that drain: 0.75 C (V_on^2 - V_0^2) / (2 P_r)
    assert times[1.0] - times[0.25] == pytest.approx(0.75 * expect / 0.25, rel=0.1)


def test_converter_trip_leaves_an_induction_generator():
    """Both converters blocked: the rotor current flows in the crowbar and the machine runs as an induction
    generator with R_r + R_cb: its torque is the equivalent circuit's at the same slip and terminal voltage
    (at the rated slip -0.17 with a 0.1 pu crowbar that is about rated torque, not a loss of torque), and it
    draws its magnetising current from the grid (reactive power absorbed, terminal voltage sagging)."""
    gi, outs = run([{"kind": "converter_trip", "start_s": 0.5, "converters": "both"}], 1.2)
    tr = trace_window(gi, 1.0, 1.2)
    wb = gi.p.omega_b
    v_p = sequences_of(tr["vt"], tr["t"], wb)[0]
    h_p, _ = _hand_sequence_currents(gi, rated(gi)[0], v_p, 0.0, gi.p.rr + gi.r_cb)
    mean_h, _ = _torque_sequences(gi, v_p, 0.0, h_p, 0.0)
    assert tr["crowbar"].all() and outs[-1]["i_converter_pu"] == 0.0
    assert tr["te_nm"].mean() == pytest.approx(mean_h, rel=0.01)
    assert abs(tr["i_s"][-1]) == pytest.approx(abs(h_p), rel=0.01)
    assert outs[-1]["q_stator_var"] < -0.5 * gi.p.s_base_va and outs[-1]["v_grid_pu"] < 0.95


# ----------------------------------------------------------------------------- relays
def test_definite_time_relay():
    r = DefiniteTimeRelay("x", 1.0, 0.01)
    assert r.update(0.0, 0.5) is None
    assert r.update(0.001, 1.5) == "detected"
    assert r.update(0.005, 0.9) == "reset"                   # dropped out before the delay
    assert r.update(0.006, 1.2) == "detected"
    assert r.update(0.0159, 1.2) is None
    assert r.update(0.016, 1.2) == "acted" and r.acted_t == 0.016
    below = DefiniteTimeRelay("u", 0.8, 0.0, above=False)
    assert below.update(0.0, 0.79) == "acted"


def test_frequency_meter_reads_a_rotating_phasor():
    m = FrequencyMeter(50.0, 0.1)
    for k in range(2000):
        t = k / 4000
        f = m.push(t, cmath.exp(2j * math.pi * 0.7 * t) + 0.2 * cmath.exp(-2j * 2 * math.pi * 50 * t))
    # the ripple of a negative sequence turns at 2 f_n + 0.7 Hz, not a whole number of times in the window
    assert f == pytest.approx(50.7, abs=0.01)


def test_normal_operation_trips_nothing():
    """No fault: a minute at the rated point with the torque command swinging +-10 % (as turbulence makes it)
    and every relay has its 'does not act' row passed."""
    gi = GridInterface.from_config(None)
    w, tq = rated(gi)
    gi.reset(w, tq)
    gi.set_faults(CAT.parse([]), FaultTimeline("grid_interface"))
    for k in range(6000):
        t = k * DT
        out = gi.step(DT, w * (1 + 0.03 * math.sin(0.7 * t)), tq * (1 + 0.1 * math.sin(2.1 * t)), t)
    assert not out["tripped"]
    rows = gi.protection_rows()
    assert rows and all(r["passed"] and not r["must_act"] for r in rows)
    assert not gi.timeline.events


# ----------------------------------------------------------------------------- scenarios (batch runner)
def _scenario(name):
    from flightwind_ros.core.paths import config_path
    from flightwind_ros.turbine.scenario import load_scenario

    return load_scenario(config_path("scenarios", f"{name}.yaml"))


def test_fault_scenarios_validate():
    for name, kind in (("turbine_fault_stator_short", "stator_short_circuit"),
                       ("turbine_fault_unbalanced", "single_phase_ground_dip"),
                       ("turbine_fault_islanding", "islanding")):
        sc = _scenario(name)
        assert sc.scenario["electrical"] == "averaged" and sc.faults.faults[0].kind == kind


def test_seed_short_circuit_scenario_through_the_batch_runner():
    """``flightwind sim`` on the seed's case: the metrics' faults section holds the protection table."""
    from flightwind_ros.turbine.sim import run_scenario

    m = run_scenario(_scenario("turbine_fault_stator_short"), duration_s=5.5)
    rows = {r["protection"]: r for r in m["faults"]["protection"] if r["fault"] == "stator_short_circuit#0"}
    assert rows["stator_differential"]["action_time_s"] == pytest.approx(0.023, abs=2.5e-4)
    assert rows["crowbar"]["passed"] and m["faults"]["all_passed"]
    assert m["electrical"]["tripped"] and m["electrical"]["crowbar_firings"] >= 1
    assert m["electrical"]["i_rotor_max_pu"] > 1.8


def _turbulent_run(duration_s, wind_m_s=None):
    from flightwind_ros.turbine.sim import run_scenario

    sc = _scenario("turbine_turbulent")
    sc.scenario["electrical"] = "averaged"          # the scenario ships with the ideal generator
    if wind_m_s is not None:
        sc.wind["speed_m_s"] = wind_m_s
    return run_scenario(sc, duration_s=duration_s)


def _assert_no_protection_acted(m, gi_values):
    e = m["electrical"]
    assert not e["tripped"], e["trip_reason"]
    assert e["crowbar_firings"] == 0 and not e["crowbar_fired"]
    assert e["v_dc_max_v"] < gi_values["chopper.on_v"]
    assert e["i_converter_peak_pu"] < gi_values["rsc.current_trip_pu"]


def test_turbulent_two_minutes_trip_nothing():
    """Kaimal turbulence at 15 m/s (class B) with the averaged electrical model: no relay acts."""
    _assert_no_protection_acted(_turbulent_run(120.0), GridInterface.from_config(None).values)


@pytest.mark.slow
@pytest.mark.parametrize("wind_m_s", [11.4, 15.0])
def test_turbulent_ten_minutes_trip_nothing(wind_m_s):
    """The issue's check: a turbulent 10-minute run at rated wind (11.4 m/s) and above trips nothing
    (about 25 s each)."""
    _assert_no_protection_acted(_turbulent_run(600.0, wind_m_s), GridInterface.from_config(None).values)


@pytest.mark.slow
def test_lockstep_graph_reproduces_the_batch_stator_short_circuit(tmp_path):
    """The seed's case file as a lockstep ROS graph (the grid_interface node applies the fault through the
    same model) and through the batch runner: same electrical trajectory and the same fault timeline,
    relay details included (test_fault_graph.py has the default-suite check on turbine_lvrt.yaml)."""
    from turbine_graph_pair import graph_and_batch

    from flightwind_ros.nodes.fault_hooks import read_fault_events

    res, s, m = graph_and_batch(tmp_path, "turbine_fault_stator_short.yaml", {}, 5.4,
                                ["/grid/measurements", "/turbine/shaft", "/faults/events"], name="short")
    grid = [dict(zip(x.name, x.position)) for _, x in m["/grid/measurements"]]
    assert len(grid) == len(s["t_s"])
    for key in ("v_dc_v", "i_rotor_pu", "v_grid_pu", "tripped", "crowbar_on"):
        assert np.abs(np.array([g[key] for g in grid]) - s[key]).max() < 1e-9, key
    w = np.array([x.velocity[0] for _, x in m["/turbine/shaft"]])
    assert np.abs(w - s["rotor_speed_rad_s"]).max() < 1e-9
    label = "stator_short_circuit#0"
    graph_events = sorted((e.t_s, e.stage, e.detail) for _, msg in m["/faults/events"]
                          for e in read_fault_events(msg) if e.fault == label)
    from flightwind_ros.turbine.sim import run_scenario

    sec = run_scenario(_scenario("turbine_fault_stator_short"), 5.4)["faults"]
    batch_events = sorted((e["t_s"], e["stage"], e["detail"]) for e in sec["timeline"] if e["fault"] == label)
    assert graph_events == batch_events
    assert ("protection",) in {(e[1],) for e in graph_events}


@pytest.mark.parametrize("relay,fault,overrides", [
    ("crowbar", {"kind": "phase_jump", "start_s": 0.5, "angle_deg": 40.0}, {"crowbar.detection_delay_s": 0.001}),
    ("dc_chopper", {"kind": "converter_trip", "start_s": 0.5, "converters": "gsc"},
     {"chopper.detection_delay_s": 0.001}),
])
def test_crowbar_and_chopper_act_after_their_detection_delay(relay, fault, overrides):
    """A configured detection delay holds the action back by exactly that long (to one control sample)."""
    delay = next(iter(overrides.values()))
    gi, _ = run([fault], 0.6, overrides, trace=False)
    row = next(r for r in gi.protection_rows() if r["protection"] == relay)
    assert row["passed"]
    assert delay - 1e-9 <= row["t_acted_s"] - row["t_detected_s"] <= delay + gi.ts + 1e-9


def test_slow_crowbar_lets_the_converter_trip_on_a_terminal_short():
    """On the bolted terminal short the rotor current passes the crowbar's 1.8 pu 1.25 ms after the fault and
    the converter's 2.0 pu trip level one control sample later: a crowbar detection delay of 2 ms comes too
    late, and the converter over-current protection trips the turbine instead."""
    gi, outs = run([{"kind": "stator_short_circuit", "start_s": 0.5, "impedance_pu": 0.0}], 0.6,
                   {"crowbar.detection_delay_s": 0.002}, trace=False)
    rows = {r["protection"]: r for r in gi.protection_rows()}
    assert "crowbar" not in rows and rows["converter_overcurrent"]["passed"]
    assert rows["converter_overcurrent"]["action_time_s"] < 0.002
    assert outs[-1]["tripped"] and "RSC over-current" in gi.trip_reason
