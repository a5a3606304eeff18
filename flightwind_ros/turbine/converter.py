"""Back-to-back converter of the DFIG: rotor-side (RSC) and grid-side (GSC) converters,
DC link, DC chopper and rotor crowbar -- averaged models and controller design.

Averaged converter: each converter is an ideal controllable voltage source whose
amplitude is limited by the DC link, ``|v| <= m_max * V_dc / sqrt(3)`` peak phase
(space-vector PWM linear range), applied with one control-sample computation delay
and held for the sample (zero-order hold), as a digital controller sampling twice per
2 kHz carrier period (4 kHz) does. The switched-PWM model for harmonic studies is
:mod:`flightwind_ros.turbine.pwm_converter` (offline, docs/turbine_harmonics.md).

RSC current loop (complex-vector PI + decoupling, in the grid-synchronous frame):
``v_r* = Kp e + Ki integral(e) + j (w_s - w_r) psi_r`` with ``psi_r = Lm i_s + Lr i_r`` from the
measured currents. After decoupling the plant is ``1 / (R_r + s L_r'/w_b)`` with the
transient rotor inductance ``L_r' = L_r - L_m^2 / L_s``. Internal-model control with
closed-loop bandwidth ``alpha_c`` (Harnefors & Nee, IEEE Trans. Ind. Appl. 34(1), 1998)
gives ``Kp = alpha_c L_r' / w_b``, ``Ki = alpha_c R_r``: the ideal loop is ``alpha_c / s``.
The sampled loop (ZOH plant, one-sample delay, forward-Euler PI) is built exactly by
:func:`current_loop_discrete` and its margins come from ``control.margin``.

GSC current loop: the same design on the grid filter ``1 / (R_f + s L_f / w_b)``.
DC-link loop: ``C V_dc0 dV/dt = P_gsc - P_rsc``; the rotor power is fed forward and a PI
on the DC voltage trims the rest: ``Kp = C V0 w_c``, ``Ki = Kp w_c / 4``
(phase margin atan(4) = 76 deg before the current-loop lag).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from flightwind_ros.core.params import Param, ParamSchema, fail

CONVERTER_PARAMS = [
    Param("rsc.bandwidth_hz", 150.0, "RSC current-loop design bandwidth alpha_c / 2 pi (IMC)", "Hz",
          min=10.0, max=800.0),
    Param("rsc.sample_rate_hz", 4000.0, "controller sampling rate (2 samples per 2 kHz carrier period)", "Hz",
          min=500.0, max=20000.0),
    Param("rsc.current_limit_pu", 1.25, "rotor current reference limit (converter continuous rating), referred",
          "pu", min=0.2, max=3.0),
    Param("rsc.current_trip_pu", 2.0, "RSC over-current trip (IGBT peak rating), referred to the stator", "pu",
          min=0.5, max=5.0),
    Param("rsc.modulation_max", 1.0, "max modulation index (1 = SVPWM linear limit, peak phase V_dc/sqrt 3)", "",
          min=0.5, max=1.155),
    Param("gsc.bandwidth_hz", 150.0, "GSC current-loop design bandwidth (IMC)", "Hz", min=10.0, max=800.0),
    Param("gsc.filter_l_pu", 0.15, "grid filter (choke + GSC transformer) inductance on the machine base", "pu",
          min=0.01, max=1.0),
    Param("gsc.filter_r_pu", 0.003, "grid filter resistance on the machine base", "pu", min=0.0, max=0.1,
          min_exclusive=True),
    Param("gsc.ac_voltage_v", 690.0, "GSC AC line-line voltage (through its step-down winding)", "V",
          min=100.0, max=5000.0),
    Param("gsc.vt_filter_hz", 50.0, "first-order low-pass on the GSC terminal-voltage feed-forward, small-signal "
          "only (bypassed in LVRT and on steps > 0.05 pu); 0 = unfiltered",
          "Hz", min=0.0, max=2000.0),
    Param("gsc.current_limit_pu", 0.45, "GSC current limit on the machine base", "pu", min=0.05, max=2.0),
    Param("gsc.lvrt_reactive_support", True,
          "in LVRT mode the GSC injects the capacitive current of the reactive law that the RSC cannot: all of it "
          "while the crowbar blocks the RSC, the part beyond the rotor-current limit otherwise (reactive priority "
          "within gsc.current_limit_pu, up to gsc.lvrt_reactive_max_pu)"),
    Param("gsc.lvrt_reactive_max_pu", 0.4,
          "GSC reactive current in LVRT mode at most; the DC-link active current keeps the rest of the rating "
          "(0.4 of 0.45 pu leaves 0.21 pu)", "pu", min=0.0, max=2.0),
    Param("dc_link.voltage_ref_v", 1150.0, "DC-link voltage reference", "V", min=100.0, max=10000.0),
    Param("dc_link.capacitance_f", 0.033, "DC-link capacitance (MathWorks 10 mF for 1.5 MW, scaled x 10/3)", "F",
          min=1e-4, max=1.0),
    Param("dc_link.bandwidth_hz", 8.0, "DC-voltage loop crossover (rotor-power feedforward does the rest)", "Hz",
          min=0.5, max=50.0),
    Param("dc_link.trip_v", 1500.0, "DC over-voltage trip", "V", min=100.0, max=20000.0),
    Param("chopper.on_v", 1265.0, "DC chopper switch-on voltage (1.10 x ref)", "V", min=100.0, max=20000.0),
    Param("chopper.off_v", 1207.5, "DC chopper switch-off voltage (1.05 x ref)", "V", min=100.0, max=20000.0),
    Param("chopper.resistance_ohm", 1.6, "DC chopper resistance (about 1 MW at the on voltage)", "ohm",
          min=0.01, max=1000.0),
    Param("crowbar.resistance_pu", 0.10, "crowbar resistance referred to the stator", "pu", min=0.0, max=2.0,
          min_exclusive=True),
    Param("crowbar.on_current_pu", 1.8, "rotor current that fires the crowbar", "pu", min=0.5, max=5.0),
    Param("crowbar.on_dc_v", 1380.0, "DC voltage that fires the crowbar (1.2 x ref)", "V", min=100.0, max=20000.0),
    Param("crowbar.off_current_pu", 1.4, "rotor current below which the crowbar may release", "pu", min=0.1, max=5.0),
    Param("crowbar.min_on_s", 0.02, "minimum crowbar on-time", "s", min=0.0, max=2.0),
    Param("crowbar.max_on_s", 0.1, "crowbar released after this time whatever the current (re-fires if needed)",
          "s", min=0.0, max=10.0),
    Param("crowbar.energy_rating_j", 1.6e6, "crowbar resistor energy per fault (design rule: 2 firings, dip and "
          "recovery, each max_on_s at 4 pu winding current, the sudden-short-circuit value: 2 x 0.1 s x 0.1 pu x 4^2 "
          "x 5 MVA)", "J", min=0.0, min_exclusive=True),
]


def _check_converter(v: dict) -> None:
    vref = v["dc_link.voltage_ref_v"]
    if not v["chopper.off_v"] < v["chopper.on_v"]:
        fail("chopper.off_v", v["chopper.off_v"], f"must be below chopper.on_v = {v['chopper.on_v']}")
    if not vref < v["chopper.off_v"]:
        fail("chopper.off_v", v["chopper.off_v"], f"must be above dc_link.voltage_ref_v = {vref}")
    if not v["chopper.on_v"] < v["dc_link.trip_v"]:
        fail("chopper.on_v", v["chopper.on_v"], f"must be below dc_link.trip_v = {v['dc_link.trip_v']}")
    if not vref < v["crowbar.on_dc_v"] <= v["dc_link.trip_v"]:
        fail("crowbar.on_dc_v", v["crowbar.on_dc_v"], f"must be in ({vref}, dc_link.trip_v = {v['dc_link.trip_v']}]")
    if v["gsc.lvrt_reactive_max_pu"] > v["gsc.current_limit_pu"]:
        fail("gsc.lvrt_reactive_max_pu", v["gsc.lvrt_reactive_max_pu"],
             f"must not exceed the GSC rating gsc.current_limit_pu = {v['gsc.current_limit_pu']}")
    if not v["rsc.current_limit_pu"] < v["crowbar.on_current_pu"] <= v["rsc.current_trip_pu"]:
        fail("crowbar.on_current_pu", v["crowbar.on_current_pu"],
             f"must be in (rsc.current_limit_pu = {v['rsc.current_limit_pu']}, "
             f"rsc.current_trip_pu = {v['rsc.current_trip_pu']}]")
    if v["crowbar.max_on_s"] < v["crowbar.min_on_s"]:
        fail("crowbar.max_on_s", v["crowbar.max_on_s"], f"must be >= crowbar.min_on_s = {v['crowbar.min_on_s']}")
    if v["crowbar.off_current_pu"] >= v["crowbar.on_current_pu"]:
        fail("crowbar.off_current_pu", v["crowbar.off_current_pu"],
             f"must be below crowbar.on_current_pu = {v['crowbar.on_current_pu']}")
    for key in ("rsc.bandwidth_hz", "gsc.bandwidth_hz"):
        if v[key] > v["rsc.sample_rate_hz"] / 10.0:
            fail(key, v[key], f"must be at most rsc.sample_rate_hz / 10 = {v['rsc.sample_rate_hz'] / 10.0} "
                 "(a sampled current loop cannot be faster)")


CONVERTER_SCHEMA = ParamSchema("converter", CONVERTER_PARAMS, checks=(_check_converter,))


@dataclass(frozen=True)
class PIGains:
    """PI gains of a current (pu volts per pu amp, SI time) or DC-voltage (W per V) loop."""

    kp: float
    ki: float


def imc_current_pi(bandwidth_hz: float, l_pu: float, r_pu: float, omega_b: float) -> PIGains:
    """IMC PI for the plant 1/(R + s L/w_b): Kp = alpha L / w_b, Ki = alpha R (Harnefors & Nee 1998)."""
    alpha = 2.0 * math.pi * bandwidth_hz
    return PIGains(kp=alpha * l_pu / omega_b, ki=alpha * r_pu)


def dc_link_pi(bandwidth_hz: float, capacitance_f: float, v_dc_v: float) -> PIGains:
    """PI from DC-voltage error (V) to power (W): crossover w_c, Ki = Kp w_c / 4 (PM atan 4 = 76 deg)."""
    wc = 2.0 * math.pi * bandwidth_hz
    kp = capacitance_f * v_dc_v * wc
    return PIGains(kp=kp, ki=kp * wc / 4.0)


def current_loop_discrete(l_pu: float, r_pu: float, omega_b: float, gains: PIGains, ts: float,
                          delay_samples: int = 1):
    """Sampled current loop as python-control discrete systems (exact, no Pade).

    Plant ``1/(R + s L/w_b)`` with zero-order hold, ``delay_samples`` of computation delay,
    forward-Euler PI ``Kp + Ki Ts/(z - 1)``. Returns ``(L, T)``: loop gain and closed loop
    reference -> current. Margins/bandwidth in rad/s of the continuous time.
    """
    import control

    tau = l_pu / (omega_b * r_pu)
    a = math.exp(-ts / tau)
    plant = control.tf([(1.0 - a) / r_pu], [1.0, -a], ts)
    pi = control.tf([gains.kp, gains.ki * ts - gains.kp], [1.0, -1.0], ts)
    delay = control.tf([1.0], [1.0] + [0.0] * delay_samples, ts)
    # no minreal: the IMC PI zero 1 - Ki Ts/Kp lies near the plant pole a = exp(-Ts/tau), and cancelling the
    # pair (minreal's default tolerance did) shifted the figures by ~1e-3 relative
    loop = pi * delay * plant
    return loop, control.feedback(loop, 1)


def loop_figures(loop, closed) -> dict:
    """Crossover, phase/gain margins and closed-loop -3 dB bandwidth of a loop (Hz, deg, dB)."""
    import control

    gm, pm, wcg, wcp = control.margin(loop)
    bw = bandwidth_rad_s(closed)
    return {"crossover_hz": float(wcp) / (2 * math.pi), "phase_margin_deg": float(pm),
            "gain_margin_db": float(20 * math.log10(gm)) if np.isfinite(gm) and gm > 0 else float("inf"),
            "bandwidth_hz": bw / (2 * math.pi)}


def bandwidth_rad_s(closed, dbdrop: float = -3.0) -> float:
    """First frequency (rad/s) where |T| falls ``dbdrop`` dB below its DC gain.

    ``control.bandwidth`` for continuous systems; for sampled ones (where python-control 0.10.2
    brackets beyond Nyquist and fails) the same definition is solved on [0, Nyquist] with brentq.
    """
    import control
    from scipy.optimize import brentq

    if not closed.isdtime():
        return float(control.bandwidth(closed, dbdrop))
    ts = closed.dt
    dc = abs(complex(closed(1.0)))
    target = dc * 10 ** (dbdrop / 20.0)
    f = lambda w: abs(complex(closed(np.exp(1j * w * ts)))) - target  # noqa: E731
    grid = np.linspace(1e-3, math.pi / ts, 2000)
    vals = np.array([f(w) for w in grid])
    idx = np.nonzero(vals < 0)[0]
    if idx.size == 0:
        return float("inf")
    k = int(idx[0])
    return float(brentq(f, grid[k - 1], grid[k])) if k > 0 else float(grid[0])


def dc_link_loop(capacitance_f: float, v_dc_v: float, gains: PIGains, gsc_bandwidth_hz: float, s_base_va: float):
    """Continuous DC-voltage loop: PI (W/V) -> GSC current loop (first order) -> 1/(C V0 s).

    Returns ``(L, T)`` python-control transfer functions.
    """
    import control

    ag = 2.0 * math.pi * gsc_bandwidth_hz
    pi = control.tf([gains.kp, gains.ki], [1.0, 0.0])
    lag = control.tf([ag], [1.0, ag])
    cap = control.tf([1.0], [capacitance_f * v_dc_v, 0.0])
    loop = pi * lag * cap
    return loop, control.feedback(loop, 1)


# Design rules of the converter loops (issue: "current loop bandwidth >= 100 Hz and phase margin > 45 deg,
# verified with python-control margins on the linearised loop"); the DC-voltage loop is the outer loop of
# the GSC current loop: PM > 45 deg and at least 5x slower (cascade separation, our rule).
CURRENT_LOOP_MIN_BANDWIDTH_HZ = 100.0
CURRENT_LOOP_MIN_PHASE_MARGIN_DEG = 45.0
DC_LINK_MIN_PHASE_MARGIN_DEG = 45.0
DC_LINK_MIN_SEPARATION = 5.0


def current_loop_polynomials(l_pu: float, r_pu: float, omega_b: float, gains: PIGains, ts: float,
                             delay_samples: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator (coefficients in z, highest power first) of the loop gain ``L = N/D`` of
    :func:`current_loop_discrete`: ``N = (Kp z + Ki Ts - Kp) (1 - a)/R``, ``D = (z - 1) z^d (z - a)``, with
    ``a = exp(-Ts R w_b / L)``. The closed loop is ``T = N / (N + D)``."""
    a = math.exp(-ts * omega_b * r_pu / l_pu)
    num = np.array([gains.kp, gains.ki * ts - gains.kp]) * ((1.0 - a) / r_pu)
    den = np.polymul(np.polymul([1.0, -1.0], [1.0] + [0.0] * delay_samples), [1.0, -a])
    return num, den


def _first_root(f, grid: np.ndarray, values: np.ndarray, where: np.ndarray) -> float | None:
    """The first sign change of ``values`` on ``grid`` among the intervals flagged ``where``, refined by
    bisection of ``f`` to machine precision; None when there is none."""
    idx = np.nonzero((np.signbit(values[:-1]) != np.signbit(values[1:])) & where)[0]
    if idx.size == 0:
        return None
    lo, hi = float(grid[idx[0]]), float(grid[idx[0] + 1])
    f_lo = f(lo)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        f_mid = f(mid)
        if (f_mid < 0) == (f_lo < 0):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@lru_cache(maxsize=128)
def _sampled_current_loop_figures(l_pu, r_pu, omega_b, kp, ki, ts):
    """:func:`loop_figures` of the sampled current loop from its exact frequency response, in numpy.

    The same definitions as python-control's ``margin`` / ``bandwidth`` on :func:`current_loop_discrete`
    (test_converter.py compares them over a range of designs), without importing python-control, which costs
    the ``grid_interface`` node about 1 CPU s at start-up: gain crossover |L| = 1 and phase crossover
    (L real and negative) on ``z = exp(j w Ts)``, ``0 < w < pi/Ts``; the -3 dB bandwidth of ``T`` is the first
    frequency where ``|T|`` drops 3 dB below ``|T(1)|``, on the same grid as :func:`bandwidth_rad_s`.
    """
    num, den = current_loop_polynomials(l_pu, r_pu, omega_b, PIGains(kp, ki), ts)
    den_t = np.polyadd(num, den)

    def loop(w):
        z = np.exp(1j * w * ts)
        return np.polyval(num, z) / np.polyval(den, z)

    def closed_mag(w):
        z = np.exp(1j * w * ts)
        return np.abs(np.polyval(num, z) / np.polyval(den_t, z))

    nyquist = math.pi / ts
    w = np.geomspace(1e-3, nyquist, 20000)
    lw = loop(w)
    wcp = _first_root(lambda x: abs(loop(x)) - 1.0, w, np.abs(lw) - 1.0, np.ones(w.size - 1, bool))
    wcg = _first_root(lambda x: loop(x).imag, w, lw.imag, (lw.real[:-1] < 0) & (lw.real[1:] < 0))
    if wcp is not None:
        # the phase continued from the grid (the loop's -90 deg at low frequency falls below -180 deg when unstable)
        k = min(int(np.searchsorted(w, wcp)), w.size - 1)
        ph = np.unwrap(np.angle(lw[:k + 1]))[-1]
        here = float(np.angle(loop(wcp)))
        pm = math.degrees(here + 2 * math.pi * round((ph - here) / (2 * math.pi))) + 180.0
    else:
        pm = float("inf")
    gm = 1.0 / abs(loop(wcg)) if wcg is not None else float("inf")
    target = abs(np.polyval(num, 1.0) / np.polyval(den_t, 1.0)) * 10 ** (-3.0 / 20.0)
    grid = np.linspace(1e-3, nyquist, 2000)
    below = closed_mag(grid) - target
    if below[0] < 0:
        bw = float(grid[0])
    else:
        bw = _first_root(lambda x: closed_mag(x) - target, grid, below, np.ones(grid.size - 1, bool))
        bw = float("inf") if bw is None else bw
    fig = {"crossover_hz": (wcp if wcp is not None else float("nan")) / (2 * math.pi),
           "phase_margin_deg": float(pm),
           "gain_margin_db": float(20 * math.log10(gm)) if np.isfinite(gm) and gm > 0 else float("inf"),
           "bandwidth_hz": bw / (2 * math.pi)}
    return tuple(sorted(fig.items()))


def sampled_current_loop_figures(l_pu: float, r_pu: float, omega_b: float, gains: PIGains, ts: float) -> dict:
    """:func:`loop_figures` of :func:`current_loop_discrete`, from the exact frequency response without
    python-control (cached: a design is checked at every ``GridInterface`` construction)."""
    return dict(_sampled_current_loop_figures(float(l_pu), float(r_pu), float(omega_b), float(gains.kp),
                                              float(gains.ki), float(ts)))


def current_loop_verdict(fig: dict) -> dict:
    """Pass/fail of a current loop's figures against the design rules (-3 dB bandwidth, phase margin)."""
    bw_ok = fig["bandwidth_hz"] >= CURRENT_LOOP_MIN_BANDWIDTH_HZ
    pm_ok = fig["phase_margin_deg"] > CURRENT_LOOP_MIN_PHASE_MARGIN_DEG
    return {"bandwidth_ok": bool(bw_ok), "phase_margin_ok": bool(pm_ok), "pass": bool(bw_ok and pm_ok),
            "rule": f"closed-loop -3 dB bandwidth >= {CURRENT_LOOP_MIN_BANDWIDTH_HZ:g} Hz and phase margin > "
                    f"{CURRENT_LOOP_MIN_PHASE_MARGIN_DEG:g} deg"}


def dc_link_verdict(fig: dict, gsc_bandwidth_hz: float) -> dict:
    """Pass/fail of the DC-voltage loop: PM > 45 deg, -3 dB bandwidth <= GSC current-loop bandwidth / 5."""
    pm_ok = fig["phase_margin_deg"] > DC_LINK_MIN_PHASE_MARGIN_DEG
    sep = gsc_bandwidth_hz / fig["bandwidth_hz"] if fig["bandwidth_hz"] > 0 else float("inf")
    sep_ok = sep >= DC_LINK_MIN_SEPARATION
    return {"phase_margin_ok": bool(pm_ok), "separation": float(sep), "separation_ok": bool(sep_ok),
            "pass": bool(pm_ok and sep_ok),
            "rule": f"phase margin > {DC_LINK_MIN_PHASE_MARGIN_DEG:g} deg and -3 dB bandwidth at least "
                    f"{DC_LINK_MIN_SEPARATION:g}x below the GSC current loop's"}


def converter_voltage_limit_pu(v_dc_v: float, ac_base_ll_v: float, modulation_max: float = 1.0) -> float:
    """Max averaged AC voltage (peak phase) in pu of ``ac_base_ll_v``: m V_dc/sqrt(3) / (sqrt(2/3) V_LL)."""
    return modulation_max * v_dc_v / (math.sqrt(2.0) * ac_base_ll_v)


def chopper_power_w(v_dc_v: float, resistance_ohm: float, on: bool) -> float:
    """Power dissipated by the DC chopper resistor."""
    return v_dc_v * v_dc_v / resistance_ohm if on else 0.0
