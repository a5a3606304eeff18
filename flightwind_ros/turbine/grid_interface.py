"""The turbine's electrical system in one object: DFIG + rotor/grid-side converters +
DC link + transformer/grid + LVRT, stepped from the mechanical loop.

Use::

    gi = GridInterface.from_config(None)                  # shipped defaults (config/turbines/nrel5mw/dfig.yaml)
    gi.reset(omega_gen_rad_s, torque_ref_nm)              # electrical steady state
    out = gi.step(dt_s, omega_gen_rad_s, torque_ref_nm, t_s)   # advance to t_s + dt_s
    J dw/dt = T_shaft_hss - out["torque_em_nm"]           # in the runner

Sign conventions
----------------
* ``torque_em_nm``: electromagnetic torque on the generator (high-speed) shaft, **positive
  when generating**, acting *against* the rotation; same sign as ``torque_ref_nm`` (the NREL
  controller's generator-torque command).
* Powers are generator convention: ``p_*_w > 0`` = delivered towards the grid,
  ``q_*_var > 0`` = reactive power delivered (over-excited / capacitive).
* ``i_q_pu`` is the reactive current at the turbine terminals in pu of rated current,
  positive capacitive (voltage supporting); ``i_rotor_pu`` is the rotor-current magnitude
  referred to the stator (pu), the quantity the converter limit applies to.

Electrical network (per unit, synchronous frame at nominal frequency, motor-convention
current states ``x = [i_s, i_r, i_f]``: stator, rotor, grid filter)::

    source v_th --[R_l, L_l]-- terminal v_t --+-- stator (DFIG, dfig.py)
                                              +-- [R_f, L_f] -- GSC voltage v_c

The stator-line loop, rotor loop and filter loop give ``M p x = w_b (E u - (R + j W M) x)``;
it is linear at a given rotor speed. Both converters are digital (``rsc.sample_rate_hz``,
one-sample delay, zero-order hold). The plant is discretised exactly over one sample
(``scipy.linalg.expm``); with the linear controllers it forms a linear sampled system that
is lifted exactly over a whole mechanical step when nothing nonlinear happens
("fast" mode: one 16x22 mat-vec per step). The discrete matrices depend smoothly on the rotor
speed; they are computed exactly on a coarse speed grid (``sim.speed_bin_pu`` = 0.02 pu) and
interpolated by cubics between the nodes (:class:`SpeedTable`, error ~1e-11, checked at every
interval midpoint), so a speed that varies in turbulence costs no new ``expm``. During dips,
crowbar/chopper action, voltage saturation or after events, the same sampled model runs
sample by sample with saturation, anti-windup, protection and LVRT logic ("detailed"
mode). Both modes give the same numbers in the linear regime (``test_fast_equals_detailed``).
The DC link ``d(C V^2/2)/dt = P_gsc - P_rsc - P_chopper`` is nonlinear and integrated per
sample (detailed) or by the trapezoidal rule per step (fast), with the rotor power fed
forward to the GSC and a PI on the DC voltage.

Losses beyond copper: NREL's 94.4 % generator efficiency is more than the equivalent circuit's
copper loss. The difference at the rated point is split, as a machine's loss segregation does
(IEC 60034-2-1), into a stray-load loss ``P_LL (T / T_N)^2`` (``dfig.stray_load_loss_fraction``
of rated shaft power, IEC's assigned value by default) and a no-load loss ``P_0 |v_t|^2`` (core
loss at fixed frequency ~ flux^2, plus friction/windage), both subtracted from ``p_grid_w``. At
fixed stator voltage ``P_0`` is constant, so part-load efficiency falls below rated, as a real
generator's does (set ``dfig.rated_efficiency: 0`` to keep copper losses only).
"""
from __future__ import annotations

import cmath
import logging
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from flightwind_ros.core.errors import SimulationError
from flightwind_ros.core.faults import FaultSchedule, FaultTimeline, record_transitions
from flightwind_ros.core.params import ConfigError, Param, ParamSchema, check_multiple, fail, read_ros_params
from flightwind_ros.core.paths import config_path
from flightwind_ros.turbine import converter as conv
from flightwind_ros.turbine.dfig import (DFIG_PARAMS, DFIGParameters, J2, I2, _check_dfig, operating_point,
                                         real_matrix)
from flightwind_ros.turbine.electrical_faults import ELECTRICAL_KINDS_BY_NAME
from flightwind_ros.turbine.grid import GRID_PARAMS, FrequencyEvent, Grid
from flightwind_ros.turbine.lvrt import LVRT_PARAMS, LVRTController, LVRTSettings, _check_lvrt, curve_voltage
from flightwind_ros.turbine.protection import (PROTECTION_PARAMS, RELAYS, DefiniteTimeRelay, FrequencyMeter,
                                               protection_rows)
from flightwind_ros.turbine.symmetrical_components import fault_sequences

log = logging.getLogger(__name__)

SIM_PARAMS = [
    Param("dfig.rated_speed_rpm", 1173.7, "rated generator speed (NREL 5-MW)", "rpm", min=100.0, max=5000.0),
    Param("dfig.rated_torque_nm", 43093.55, "rated generator torque on the HSS (NREL 5-MW)", "N m", min=1.0,
          max=1e7),
    Param("control.stator_q_ref_pu", 0.0, "stator reactive power reference in normal operation (gen conv.)", "pu",
          min=-0.5, max=0.5),
    Param("sim.speed_bin_pu", 0.02, "node spacing of the rotor-speed grid on which the discrete matrices are "
          "cached and interpolated (cubic)", "pu", min=1e-4, max=0.1),
    Param("sim.speed_interpolation", "cubic", "discrete matrices between speed nodes: 4-point cubic interpolation, "
          "or exact (expm at every new speed; slow reference)", choices=("cubic", "exact")),
    Param("sim.fast_mode", True, "lift the sampled linear model over whole steps when nothing nonlinear happens"),
    Param("sim.log_events", True, "keep a per-control-sample log (t, |v_source|, |v_t|, i_q, |i_r|, crowbar) "
          "while in detailed mode: the LVRT judgement uses it (see event_log)"),
    Param("sim.settle_s", 0.3, "time after a detailed-mode event before fast mode resumes", "s", min=0.0, max=10.0),
]


def _check_rated(v: dict) -> None:
    p = DFIGParameters.from_flat(v)
    w = v["dfig.rated_speed_rpm"] * math.pi / 30.0
    s = p.slip(w)
    if not -0.5 < s < 0.5:
        fail("dfig.rated_speed_rpm", v["dfig.rated_speed_rpm"],
             f"gives slip {s:.3f}; a DFIG works within |slip| < 0.5 of {p.omega_sync_mech * 30 / math.pi:.1f} rpm")


GRID_INTERFACE_SCHEMA = ParamSchema(
    "grid_interface", DFIG_PARAMS + conv.CONVERTER_PARAMS + GRID_PARAMS + LVRT_PARAMS + PROTECTION_PARAMS + SIM_PARAMS,
    checks=(_check_dfig, conv._check_converter, _check_lvrt, _check_rated))

DEFAULT_CONFIG = ("turbines", "nrel5mw", "dfig.yaml")


def _cplx(a, i):
    return complex(a[i], a[i + 1])


@dataclass
class _Sampled:
    phi: np.ndarray
    gam: np.ndarray
    ct: np.ndarray
    dt: np.ndarray


# parameters that do not enter the discrete network/controller matrices (dips, LVRT logic, protection
# thresholds, DC-link loop, stepping options): instances differing only in these share speed tables
_NON_MATRIX_PREFIXES = ("grid.dip.", "grid.freq.", "grid.voltage_pu", "lvrt.", "chopper.", "dc_link.", "control.",
                        "crowbar.on_", "crowbar.off_", "crowbar.min_on_s", "crowbar.max_on_s",
                        "crowbar.energy_rating_j", "crowbar.detection_", "protection.", "rsc.trip_delay_s",
                        "sim.fast_mode", "sim.settle_s", "sim.log_events",
                        "rsc.current_", "rsc.modulation_max", "gsc.current_limit_pu", "gsc.ac_voltage_v",
                        "gsc.lvrt_reactive_support", "gsc.lvrt_reactive_max_pu",
                        "dfig.rated_efficiency", "dfig.stray_load_loss_fraction")
_TABLES: dict = {}
_FF_BYPASS_PU = 0.05              # |v_t - v_ff| above which the GSC feed-forward filter is bypassed
NXI = 16                          # sampled closed-loop state: x(6), z_r, z_f, v_r, v_c, v_ff (2 each)
_RELAY_EVENTS_MAX = 20            # timeline entries per (fault, relay, stage); the rest are counted only
_EVENT_LOG_MAX = 100_000          # ~25 s of detailed-mode samples at 4 kHz (~12 MB); later samples are not logged


def _lagrange4(u: float):
    """Weights of the cubic through nodes -1, 0, 1, 2 at u in [0, 1)."""
    um, u1, u2 = u + 1.0, u - 1.0, u - 2.0
    return (-u * u1 * u2 / 6.0, um * u1 * u2 / 2.0, -um * u * u2 / 2.0, um * u * u1 / 6.0)


_RELAY_TEXT = {"converter_overcurrent": "RSC over-current", "stator_differential": "stator differential",
               "undervoltage": "under-voltage", "overvoltage": "over-voltage", "underfrequency": "under-frequency",
               "overfrequency": "over-frequency"}
_A120 = cmath.exp(2j * math.pi / 3)
_LEGS = {"a": 0, "b": 1, "c": 2}


@dataclass
class _FaultEffects:
    """What the electrical faults do during one mechanical step (built by ``GridInterface._prepare_faults``)."""

    active: list = field(default_factory=list)      # active electrical faults (Fault)
    rotations: list = field(default_factory=list)   # (FrequencyEvent, end_s) of frequency faults started
    phase_rad: float = 0.0                          # phase jumps
    dips: list = field(default_factory=list)        # three_phase_dip faults (active or in their recovery ramp)
    unbalanced: list = field(default_factory=list)  # (V1, V2) per unbalanced dip
    net: tuple | None = None                        # (rl, ll) of the source's Thevenin equivalent, pu
    k_source: complex = 1.0                         # source scaling of that equivalent
    z_fault: complex | None = None                  # stator short-circuit impedance (pu) when one is active
    rsc_blocked: bool = False
    gsc_blocked: bool = False
    leg: tuple | None = None                        # (leg index, device, kind) of an RSC IGBT fault
    cdc_factor: float = 1.0
    label: str | None = None

    @property
    def quiet(self) -> bool:
        """True when the source and network are constant (fast mode allowed): no fault but a degraded DC
        capacitor and the phase a finished frequency event left behind."""
        kinds = {f.kind for f in self.active} - {"dc_capacitor_degradation"}
        return not kinds and not self.dips and all(math.isfinite(e) for _, e in self.rotations)


class SpeedTable:
    """A matrix-valued smooth function of rotor speed ``f(omega_r_pu)``, cached on a uniform grid.

    Between the nodes ``k h`` and ``(k+1) h`` it is the cubic through the four nodes ``k-1 .. k+2``
    (4-point Lagrange). Interpolation error ``|e| <= (9/16) h^4 max|d4f/dw4| / 4!``, largest at the
    interval midpoint (the maximum of the node polynomial on the central interval). Every interval
    is checked when first used: the exact value at its midpoint is computed and the relative error
    (to ``max(1, max|f|)``) is kept in ``max_midpoint_error`` (above ``tolerance``: a warning).
    ``exact=True`` evaluates ``f`` at every new speed instead (slow reference).
    The discrete DFIG/network/controller matrices are analytic in speed (``A = A0 + w A1``), so a
    coarse grid suffices: with h = 0.02 pu the measured error is ~1e-11 (``test_speed_table_error``).
    """

    def __init__(self, func, h: float, exact: bool = False, tolerance: float = 1e-8):
        self.func, self.h, self.exact, self.tolerance = func, h, exact, tolerance
        self._nodes: dict = {}
        self._stacks: dict = {}
        self._memo_w = None
        self._memo = None
        self.shape = None
        self.max_midpoint_error = 0.0
        self.evaluations = 0

    def _eval(self, w: float) -> np.ndarray:
        self.evaluations += 1
        v = np.asarray(self.func(w), float)
        self.shape = v.shape
        return v

    def _stack(self, k: int) -> np.ndarray:
        st = self._stacks.get(k)
        if st is None:
            rows = []
            for j in (k - 1, k, k + 1, k + 2):
                nd = self._nodes.get(j)
                if nd is None:
                    nd = self._nodes[j] = self._eval(j * self.h).ravel()
                rows.append(nd)
            st = np.stack(rows)
            exact = self._eval((k + 0.5) * self.h).ravel()
            err = float(np.max(np.abs(np.dot(_lagrange4(0.5), st) - exact)) / max(1.0, float(np.max(np.abs(exact)))))
            self.max_midpoint_error = max(self.max_midpoint_error, err)
            if err > self.tolerance:
                log.warning("speed table: interpolation error %.2e at %.4f pu exceeds %.1e; reduce sim.speed_bin_pu",
                            err, (k + 0.5) * self.h, self.tolerance)
            self._stacks[k] = st
        return st

    def __call__(self, w_pu: float) -> np.ndarray:
        if w_pu == self._memo_w:
            return self._memo
        if self.exact:
            out = self._eval(w_pu)
        else:
            pos = w_pu / self.h
            k = math.floor(pos)
            st = self._stack(k)
            out = np.dot(_lagrange4(pos - k), st).reshape(self.shape)
        self._memo_w, self._memo = w_pu, out
        return out


class GridInterface:
    """DFIG + converters + DC link + grid + LVRT with a mechanical-step API (see module doc)."""

    def __init__(self, values: dict | None = None, source: str | None = None):
        v = GRID_INTERFACE_SCHEMA.validate(values or {}, source=source)
        self.values = v
        self.p = p = DFIGParameters.from_flat(v)
        self.grid = Grid.from_flat(v, p.f_hz)
        self.lvrt_settings = LVRTSettings.from_flat(v)
        self.ts = 1.0 / v["rsc.sample_rate_hz"]
        self.rl, self.ll = self.grid.r_pu, self.grid.x_pu
        self.rf, self.lf = v["gsc.filter_r_pu"], v["gsc.filter_l_pu"]
        # transient rotor inductance seen through the stator and the (known) transformer/line reactance
        self.lr_transient = p.lr - p.lm ** 2 / (p.ls + self.ll)
        self.rsc_gains = conv.imc_current_pi(v["rsc.bandwidth_hz"], self.lr_transient, p.rr, p.omega_b)
        self.gsc_gains = conv.imc_current_pi(v["gsc.bandwidth_hz"], self.lf, self.rf, p.omega_b)
        self.rsc_loop = conv.sampled_current_loop_figures(self.lr_transient, p.rr, p.omega_b, self.rsc_gains,
                                                          self.ts)
        verdict = conv.current_loop_verdict(self.rsc_loop)
        if not verdict["pass"]:
            # the design rule, on the linearised sampled loop (ZOH plant, one-sample delay, PI)
            raise ConfigError(
                "rsc.bandwidth_hz", v["rsc.bandwidth_hz"],
                f"gives an RSC current loop (sampled at {v['rsc.sample_rate_hz']:g} Hz, IMC PI, python-control) "
                f"with closed-loop -3 dB bandwidth {self.rsc_loop['bandwidth_hz']:.1f} Hz and phase margin "
                f"{self.rsc_loop['phase_margin_deg']:.1f} deg; the design rule needs {verdict['rule']}", source)
        f_ff = v["gsc.vt_filter_hz"]
        self.ff_alpha = 1.0 - math.exp(-2.0 * math.pi * f_ff * self.ts) if f_ff > 0 else 1.0
        self.vdc_ref = v["dc_link.voltage_ref_v"]
        self.cdc = v["dc_link.capacitance_f"]
        self.dc_gains = conv.dc_link_pi(v["dc_link.bandwidth_hz"], self.cdc, self.vdc_ref)
        self.ir_lim = v["rsc.current_limit_pu"]
        self.ir_trip = v["rsc.current_trip_pu"]
        self.if_lim = v["gsc.current_limit_pu"]
        self.gsc_q_max = v["gsc.lvrt_reactive_max_pu"] if v["gsc.lvrt_reactive_support"] else 0.0
        self.m_max = v["rsc.modulation_max"]
        self.r_cb = v["crowbar.resistance_pu"]
        self.crowbar_energy_rating_j = v["crowbar.energy_rating_j"]
        self.r_ch = v["chopper.resistance_ohm"]
        self.vdc_trip = v["dc_link.trip_v"]
        self.q_ref = v["control.stator_q_ref_pu"]
        self.bin = v["sim.speed_bin_pu"]
        self.fast_enabled = v["sim.fast_mode"]
        self.settle_s = v["sim.settle_s"]
        self.log_events = v["sim.log_events"]
        self._exact = v["sim.speed_interpolation"] == "exact"
        # speed tables are shared by every instance with the same matrix-relevant parameters
        # (a power-curve sweep or a test suite builds many); only their inputs are in the key
        tkey = repr(sorted((k, val) for k, val in v.items() if not k.startswith(_NON_MATRIX_PREFIXES)))
        tables = _TABLES.get(tkey)
        if tables is None:
            tables = _TABLES[tkey] = {
                "sampled": {cb: SpeedTable(lambda w, cb=cb, gi=self: gi._sampled_block(w, cb), self.bin, self._exact)
                            for cb in (False, True)},
                "lifted": {}, "faults": {}}
        self._sampled_tables = tables["sampled"]
        self._lifted_tables = tables["lifted"]
        self._fault_tables = tables["faults"]
        self.p_noload_w, self.p_stray_rated_w = self._loss_split()
        self.lvrt = LVRTController(self.lvrt_settings, v["crowbar.on_current_pu"], v["crowbar.off_current_pu"],
                                   v["crowbar.on_dc_v"], v["crowbar.min_on_s"], v["chopper.on_v"],
                                   v["chopper.off_v"], v["crowbar.max_on_s"], v["crowbar.detection_delay_s"],
                                   v["chopper.detection_delay_s"])
        self.lvrt.on_event = self._relay_event
        self.faults = FaultSchedule((), "turbine")
        self.timeline = FaultTimeline("grid_interface")
        self.record_trace = False        # True: keep a per-control-sample trace (self.trace) in detailed mode
        self.t = 0.0
        self._dt_checked = None
        self._reset_state()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_config(cls, path=None, overrides: dict | None = None) -> "GridInterface":
        """Load a ros__parameters file (None = shipped ``config/turbines/nrel5mw/dfig.yaml``)."""
        path = config_path(*DEFAULT_CONFIG) if path is None else path
        values = read_ros_params(path)
        if overrides:
            values.update(overrides)
        return cls(values, source=str(path))

    def _loss_split(self) -> tuple[float, float]:
        """(no-load loss at 1 pu voltage, stray-load loss at rated torque), W, calibrated so that the
        rated point has ``dfig.rated_efficiency`` (copper losses from the equivalent circuit)."""
        eta = self.values["dfig.rated_efficiency"]
        if eta <= 0:
            return 0.0, 0.0
        op = self.rated_point()
        p_out = -(op["p_s_pu"] + op["p_r_pu"])
        p_mech = -op["p_mech_pu"]
        k = p_out / p_mech - eta
        if k < 0:
            raise ConfigError("dfig.rated_efficiency", eta,
                              f"must not exceed the copper-loss-only efficiency {p_out / p_mech:.4f} of this machine")
        f_ll = self.values["dfig.stray_load_loss_fraction"]
        if f_ll > k:
            raise ConfigError("dfig.stray_load_loss_fraction", f_ll,
                              f"must not exceed the rated loss beyond copper, {k:.4f} of shaft power "
                              f"(copper-only efficiency {p_out / p_mech:.4f} - dfig.rated_efficiency {eta})")
        p_mech_w = p_mech * self.p.s_base_va
        return (k - f_ll) * p_mech_w, f_ll * p_mech_w

    def loss_beyond_copper_w(self, v_t_pu: float, torque_nm: float) -> float:
        """No-load loss ``P_0 v_t^2`` + stray-load loss ``P_LL (T / T_N)^2`` (W) at this voltage and torque."""
        tr = torque_nm / self.values["dfig.rated_torque_nm"]
        return self.p_noload_w * v_t_pu * v_t_pu + self.p_stray_rated_w * tr * tr

    def rated_point(self) -> dict:
        """Equivalent-circuit operating point at the rated speed and torque (unity stator PF)."""
        v = self.values
        w = v["dfig.rated_speed_rpm"] * math.pi / 30.0
        return operating_point(self.p, self.p.slip(w), -v["dfig.rated_torque_nm"] / self.p.t_base_nm, 0.0)

    # ------------------------------------------------------------------ network model
    def continuous_model(self, omega_r_pu: float, crowbar: bool = False, rl: float | None = None,
                         ll: float | None = None):
        """(A, B, Ct, Dt): dx/dt = A x + B u, v_t = Ct x + Dt u; u = [v_th, v_r, v_c] (d,q each), SI time.

        ``rl``, ``ll``: the source impedance (pu) instead of the grid's (a fault's Thevenin equivalent)."""
        p = self.p
        rl = self.rl if rl is None else rl
        ll = self.ll if ll is None else ll
        lf = self.lf
        m = np.array([[ll + p.ls, p.lm, ll], [p.lm, p.lr, 0.0], [ll, 0.0, ll + lf]])
        rr = p.rr + (self.r_cb if crowbar else 0.0)
        r = np.array([[rl + p.rs, 0.0, rl], [0.0, rr, 0.0], [rl, 0.0, rl + self.rf]])
        w = np.diag([1.0, 1.0 - omega_r_pu, 1.0])
        e = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, -1.0]])
        minv = np.linalg.inv(m)
        a = -p.omega_b * real_matrix(minv @ r + 1j * minv @ w @ m)
        b = p.omega_b * real_matrix(minv @ e)
        sel = np.hstack([I2, np.zeros((2, 2)), I2])           # line current i_s + i_f
        zl = rl * I2 + ll * J2
        ct = -zl @ sel - (ll / p.omega_b) * sel @ a
        dt = np.hstack([I2, np.zeros((2, 4))]) - (ll / p.omega_b) * sel @ b
        return a, b, ct, dt

    def _sampled_block(self, omega_r_pu: float, crowbar: bool, net: tuple | None = None) -> np.ndarray:
        """Exact one-sample plant (ZOH) at this speed as one (8, 12) block ``[[phi, gam], [ct, dt]]``;
        ``net`` = (rl, ll): another source impedance (a fault's network)."""
        a, b, ct, dt = self.continuous_model(omega_r_pu, crowbar, *(net or (None, None)))
        n, m = a.shape[0], b.shape[1]
        big = np.zeros((n + m, n + m))
        big[:n, :n] = a
        big[:n, n:] = b
        e = scipy.linalg.expm(big * self.ts)
        return np.vstack([e[:n, :], np.hstack([ct, dt])])

    def _rotating_source_block(self, omega_r_pu: float, crowbar: bool, net: tuple | None = None) -> np.ndarray:
        """(6, 2) input matrix of a source phasor rotating at ``-2 w_b`` (a negative sequence in this frame)
        over one sample, exact: ``int_0^Ts e^{A (Ts - s)} B_th R(-2 w_b s) ds`` (the top-right block of
        ``expm([[A, B_th], [0, -2 w_b J]] Ts)``, Van Loan 1978). Multiply by the phasor at the sample start."""
        a, b, _, _ = self.continuous_model(omega_r_pu, crowbar, *(net or (None, None)))
        big = np.zeros((8, 8))
        big[:6, :6] = a
        big[:6, 6:8] = b[:, 0:2]
        big[6:8, 6:8] = -2.0 * self.p.omega_b * J2
        return scipy.linalg.expm(big * self.ts)[:6, 6:8]

    def _fault_table(self, what: str, crowbar: bool, net: tuple | None) -> SpeedTable:
        """Speed table of a fault network's one-sample plant (``what`` "sampled") or of its rotating-source
        input matrix ("rotating"), shared like the others."""
        key = (what, crowbar, net)
        t = self._fault_tables.get(key)
        if t is None:
            f = self._sampled_block if what == "sampled" else self._rotating_source_block
            t = self._fault_tables[key] = SpeedTable(lambda w, f=f: f(w, crowbar, net), self.bin, self._exact)
        return t

    @staticmethod
    def _split(block: np.ndarray) -> _Sampled:
        return _Sampled(block[:6, :6], block[:6, 6:], block[6:, :6], block[6:, 6:])

    def _sampled(self, key: int, crowbar: bool) -> _Sampled:
        """Exact one-sample plant at speed-bin ``key`` (speed ``key * sim.speed_bin_pu``)."""
        return self._split(self._sampled_block(key * self.bin, crowbar))

    def closed_loop_matrices(self, key: int):
        """One-sample closed-loop map xi+ = F xi + G e (normal operation, no saturation).

        xi = [x(6), z_r(2), z_f(2), v_r applied(2), v_c applied(2), v_ff(2)], e = [v_th, i_r_ref, i_f_ref].
        """
        return self._closed_loop_from(self._sampled(key, False), key * self.bin)

    def _closed_loop_from(self, s: _Sampled, wr: float):
        p, ts = self.p, self.ts
        kr, kf = self.rsc_gains, self.gsc_gains
        f = np.zeros((NXI, NXI))
        g = np.zeros((NXI, 6))
        f[0:6, 0:6] = s.phi
        f[0:6, 10:14] = s.gam[:, 2:6]
        g[0:6, 0:2] = s.gam[:, 0:2]
        f[6:8, 6:8] = I2
        f[6:8, 2:4] = -ts * I2
        g[6:8, 2:4] = ts * I2
        f[8:10, 8:10] = I2
        f[8:10, 4:6] = -ts * I2
        g[8:10, 4:6] = ts * I2
        # RSC: v_r = Kp (ir* - ir) + Ki z_r + (1 - wr) J (Lm i_s + Lr i_r)
        f[10:12, 2:4] = -kr.kp * I2 + (1 - wr) * p.lr * J2
        f[10:12, 0:2] = (1 - wr) * p.lm * J2
        f[10:12, 6:8] = kr.ki * I2
        g[10:12, 2:4] = kr.kp * I2
        # terminal-voltage feed-forward filter: v_ff+ = (1 - a) v_ff + a v_t, v_t = Ct x + Dt [v_th, v_r, v_c]
        a = self.ff_alpha
        f[14:16, 14:16] = (1.0 - a) * I2
        f[14:16, 0:6] = a * s.ct
        f[14:16, 10:14] = a * s.dt[:, 2:6]
        g[14:16, 0:2] = a * s.dt[:, 0:2]
        # GSC: v_c = v_ff+ - Lf J i_f - Kp (if* - if) - Ki z_f  (a = 1: v_ff+ = v_t, no filter)
        f[12:14, :] = f[14:16, :]
        g[12:14, :] = g[14:16, :]
        f[12:14, 4:6] += -self.lf * J2 + kf.kp * I2
        f[12:14, 8:10] = -kf.ki * I2
        g[12:14, 4:6] = -kf.kp * I2
        return f, g

    def complex_vector_loop(self, omega_gen_rad_s: float, loop: str = "rsc", n_freq: int = 4000) -> dict:
        """Margins of the full sampled model with one converter's current loop broken (both axes).

        The network, controller and delay are rotationally symmetric, so the 2x2 real loop gain
        ``L = [[a, -b], [b, a]]`` (python-control state space, frequency response) is the complex
        loop ``l(w) = a + j b`` over positive *and* negative frequencies (positive/negative
        sequence). Returns the positive-sequence crossover and phase margin, the positive-sequence
        closed-loop -3 dB bandwidth, and the negative-sequence ones, where the lightly damped
        stator natural-flux pole near -f_s makes the loop cross 0 dB several times.
        """
        import control

        wr = self.p.omega_r_pu(omega_gen_rad_s)
        f, g = self._closed_loop_from(self._split(self._sampled_block(wr, False)), wr)
        row = 10 if loop == "rsc" else 12
        col = 2 if loop == "rsc" else 4
        fo = f.copy()
        fo[row:row + 2, :] = 0.0
        b = np.zeros((NXI, 2))
        b[row, 0] = b[row + 1, 1] = 1.0
        lgain = control.ss(fo, b, -f[row:row + 2, :], np.zeros((2, 2)), self.ts)
        closed = control.ss(f, g[:, col:col + 2], np.eye(NXI)[col:col + 2, :], np.zeros((2, 2)), self.ts)
        w = np.linspace(0.5, math.pi / self.ts * 0.999, n_freq)
        lr = lgain.frequency_response(w)
        tr = closed.frequency_response(w)
        lf = lr.complex
        tf = tr.complex
        out = {}
        for name, sgn, lseq, tseq in (("pos", 1.0, lf[0, 0] + 1j * lf[1, 0], tf[0, 0] + 1j * tf[1, 0]),
                                      ("neg", -1.0, np.conj(lf[0, 0]) + 1j * np.conj(lf[1, 0]),
                                       np.conj(tf[0, 0]) + 1j * np.conj(tf[1, 0]))):
            mag = np.abs(lseq)
            idx = np.nonzero(np.diff(np.sign(mag - 1.0)))[0]
            # phase margin = angle from -1 to l(w), counted the way the Nyquist curve travels
            pms = [float(sgn * ((np.degrees(np.angle(lseq[i])) + 360.0) % 360.0 - 180.0)) for i in idx]
            low = np.nonzero(np.abs(tseq) < 10 ** (-3 / 20))[0]
            out[f"{name}_crossover_hz"] = [float(w[i] / (2 * math.pi)) for i in idx]
            out[f"{name}_phase_margin_deg"] = pms
            out[f"{name}_bandwidth_hz"] = float(w[low[0]] / (2 * math.pi)) if low.size else float("inf")
            # closest approach of the loop gain to -1: 1 / peak sensitivity (a margin at any frequency)
            rd = np.abs(1.0 + lseq)
            k = int(np.argmin(rd))
            out[f"{name}_min_return_difference"] = float(rd[k])
            out[f"{name}_min_return_difference_hz"] = float(w[k] / (2 * math.pi))
            out[f"{name}_peak_sensitivity_db"] = float(-20.0 * math.log10(rd[k])) if rd[k] > 0 else float("inf")
        # least-damped oscillatory closed-loop pole (the stator natural flux, ~-f_s in this frame)
        z = np.linalg.eigvals(f).astype(complex)
        sp = np.log(z[np.abs(z) > 0]) / self.ts
        osc = sp[np.abs(sp.imag) > 2 * math.pi * 1.0]
        if osc.size:
            p = osc[np.argmax(osc.real)]
            out["least_damped_pole_hz"] = float(abs(p.imag) / (2 * math.pi))
            out["least_damped_pole_decay_1_s"] = float(-p.real)
        out["closed_loop_stable"] = bool(np.all(np.abs(z) < 1.0))
        return out

    def _lifted_block(self, omega_r_pu: float, n: int) -> np.ndarray:
        """Closed loop lifted over ``n`` samples at this speed, one (16, 20) block: rows 0-13
        ``[F^n, G_n]`` (xi_n = F^n xi_0 + G_n e with e held), last 2 rows the terminal voltage
        ``v_t = H xi + D v_th`` stored as ``[H, D, 0]``, so one interpolation serves a fast step."""
        s = self._split(self._sampled_block(omega_r_pu, False))
        f, g = self._closed_loop_from(s, omega_r_pu)
        nz = NXI + 6
        big = np.zeros((nz, nz))
        big[:NXI, :NXI] = f
        big[:NXI, NXI:] = g
        big[NXI:, NXI:] = np.eye(6)
        pw = np.linalg.matrix_power(big, n)
        out = np.zeros((NXI + 2, nz))
        out[:NXI] = pw[:NXI]
        out[NXI:, 0:6] = s.ct
        out[NXI:, 10:14] = s.dt[:, 2:6]
        out[NXI:, NXI:NXI + 2] = s.dt[:, 0:2]
        return out

    def _lifted_table(self, n: int) -> SpeedTable:
        t = self._lifted_tables.get(n)
        if t is None:
            t = self._lifted_tables[n] = SpeedTable(lambda w, gi=self: gi._lifted_block(w, n), self.bin, self._exact)
        return t

    def interpolation_error(self) -> float:
        """Largest relative midpoint interpolation error of the speed tables used so far."""
        tabs = (list(self._sampled_tables.values()) + list(self._lifted_tables.values())
                + list(self._fault_tables.values()))
        return max(t.max_midpoint_error for t in tabs)

    # ------------------------------------------------------------------ state
    def _reset_state(self):
        self.x = np.zeros(6)
        self.zr = np.zeros(2)
        self.zf = np.zeros(2)
        self.wr = np.zeros(2)
        self.wc = np.zeros(2)
        self.vff = np.zeros(2)
        self.vdc = self.vdc_ref
        self.dc_int_w = 0.0
        self.tripped = False
        self.trip_reason = ""
        self.crowbar = False
        self.chopper = False
        self._last_event_t = -math.inf
        self.peak_converter_current_pu = 0.0
        self.peak_rotor_current_pu = 0.0
        self.mode = "fast"
        self.p_chop_w = 0.0
        self.e_chop_j = 0.0
        self.e_crowbar_j = 0.0
        self.event_log = []
        self._lvrt_start_t = None
        self._vt_end = None
        self._step_extremes = [math.inf, -math.inf, math.inf, -math.inf]
        v = self.values
        self.relays = {
            "converter_overcurrent": DefiniteTimeRelay("converter_overcurrent", self.ir_trip, v["rsc.trip_delay_s"]),
            "stator_differential": DefiniteTimeRelay("stator_differential", v["protection.differential_pu"],
                                                     v["protection.differential_delay_s"]),
            "undervoltage": DefiniteTimeRelay("undervoltage", v["protection.undervoltage_pu"],
                                              v["protection.undervoltage_delay_s"], above=False),
            "overvoltage": DefiniteTimeRelay("overvoltage", v["protection.overvoltage_pu"],
                                             v["protection.overvoltage_delay_s"]),
            "underfrequency": DefiniteTimeRelay("underfrequency", v["protection.underfrequency_hz"],
                                                v["protection.frequency_delay_s"], above=False),
            "overfrequency": DefiniteTimeRelay("overfrequency", v["protection.overfrequency_hz"],
                                               v["protection.frequency_delay_s"]),
            # measurement: control-window RMS minus (curve - 0.05 pu); acts below zero
            "lvrt_curve": DefiniteTimeRelay("lvrt_curve", 0.0, v["protection.lvrt_curve_delay_s"], above=False),
        }
        self.freq_meter = FrequencyMeter(self.p.f_hz, v["protection.frequency_window_s"])
        self.i_differential_pu = 0.0
        self.theta_slip = 0.0            # rotor phase-a axis seen from the synchronous frame (rad)
        self._fx = None                  # _FaultEffects of the current step (None: no fault)
        self._t_prev_step = None
        self._last_fault_label = None
        self._relay_event_counts = {}
        self.trace = []

    # ------------------------------------------------------------------ faults and protection
    def set_faults(self, schedule: FaultSchedule, timeline: FaultTimeline | None = None) -> None:
        """Apply the electrical faults of ``schedule`` (kinds of :mod:`.electrical_faults`; others are ignored)
        and write their injected/cleared transitions and the relays' detections and actions into ``timeline``
        (default: keep ``self.timeline``). A fault acts from the first step whose start time it covers. Called
        mid-run (an on-demand injection), faults already active are not recorded as injected again."""
        self.faults = schedule
        if timeline is not None:
            self.timeline = timeline

    def relay_delays(self) -> dict:
        """Relay name -> configured detection delay (s) (see :mod:`.protection`)."""
        return {name: (self.values[d] if d else 0.0) for name, (_, d, _) in RELAYS.items()}

    def protection_rows(self) -> list[dict]:
        """The protection-table rows of this run (:func:`.protection.protection_rows`)."""
        return protection_rows(self.faults, self.timeline, self.relay_delays(), self.ts)

    def _prepare_faults(self, t: float) -> None:
        """Set ``self._fx``, the electrical faults' effects at ``t`` (None without any)."""
        fx = self._fault_effects(t)
        if fx is not None and fx.active:
            self._last_fault_label = (fx.label, max(f.end_s for f in fx.active))
        self._fx = fx

    def _fault_effects(self, t: float) -> _FaultEffects | None:
        """What the electrical faults do at ``t`` (a step starting there keeps it for the whole step)."""
        fx = None
        tol = 1e-9
        for f in self.faults:
            if f.kind not in ELECTRICAL_KINDS_BY_NAME or t < f.start_s - tol:
                continue
            on = f.active(t)
            kind = f.kind
            if kind in ("frequency_step", "frequency_ramp"):
                fx = fx or _FaultEffects()
                rocof = f["rocof_hz_per_s"] if kind == "frequency_ramp" else 0.0
                fx.rotations.append((FrequencyEvent(f.start_s, f["delta_hz"], rocof), f.end_s if not on else math.inf))
            elif kind == "three_phase_dip" and (on or t < f.end_s + f["recovery_s"] - tol):
                fx = fx or _FaultEffects()
                fx.dips.append(f)
            if not on:
                continue
            fx = fx or _FaultEffects()
            fx.active.append(f)
            if kind in ("single_phase_ground_dip", "phase_phase_dip"):
                fx.unbalanced.append(fault_sequences(kind, f["retained_pu"],
                                                     f["phase"] if kind == "single_phase_ground_dip" else f["phases"]))
            elif kind == "phase_jump":
                fx.phase_rad += math.radians(f["angle_deg"])
            elif kind == "islanding":
                fx.net, fx.k_source = (1.0 / f["local_load_pu"], 0.0), 0.0
            elif kind == "stator_short_circuit":
                # Thevenin equivalent of source + line with the fault branch at the terminals (fundamental
                # frequency; exact in time when the fault's X/R equals the line's)
                phi = math.atan(f["x_over_r"]) if f["x_over_r"] > 0 else 0.0
                zk = f["impedance_pu"] * cmath.exp(1j * phi)
                zl = complex(self.rl, self.ll)
                zeq = zl * zk / (zl + zk)
                fx.net, fx.k_source, fx.z_fault = (zeq.real, zeq.imag), zk / (zl + zk), zk
            elif kind == "converter_trip":
                fx.rsc_blocked |= f["converters"] in ("rsc", "both")
                fx.gsc_blocked |= f["converters"] in ("gsc", "both")
            elif kind in ("igbt_short", "igbt_open"):
                fx.leg = (_LEGS[f["leg"]], f["device"], kind)
            elif kind == "dc_capacitor_degradation":
                fx.cdc_factor *= f["capacitance_factor"]
        if fx is not None and fx.active:
            # a relay's action is attributed to the latest of the active faults
            fx.label = max(fx.active, key=lambda f: (f.start_s, f.index)).label
        return fx

    def _source(self, t: float) -> tuple[complex, complex, complex]:
        """(positive part, negative-sequence part, total before the fault network's scaling) of the source
        phasor at ``t`` in the nominal-frequency frame (pu). The negative sequence rotates at ``-2 w_b``."""
        vd, vq = self.grid.source_dq(t)
        pos = complex(vd, vq)
        fx = self._fx
        if fx is None:
            return pos, 0j, pos
        th = fx.phase_rad
        for ev, end in fx.rotations:
            th += ev.phase_rad(min(t, end))
        if th:
            pos *= cmath.exp(1j * th)
        for f in fx.dips:
            r = f["retained_pu"]
            if f["recovery_s"] > 0.0 and t >= f.end_s - 1e-9:     # recovery ramp after the retained interval
                r += (1.0 - r) * min(1.0, (t - f.end_s) / f["recovery_s"])
            pos *= r
        v2 = 0j
        for s1, s2 in fx.unbalanced:
            v2 += pos * s2
            pos *= s1
        neg = v2.conjugate() * cmath.exp(-2j * self.p.omega_b * t) if v2 else 0j
        k = fx.k_source
        return k * pos, k * neg, pos + neg

    def source_dq(self, t: float) -> tuple[float, float]:
        """Source phasor (d, q), pu, with the active faults (the grid's own dips and frequency events too)."""
        pos, neg, _ = self._source(t)
        v = pos + neg
        return v.real, v.imag

    def _event_label(self) -> str | None:
        """The fault a relay's action is attributed to: the latest active one, or one cleared less than 1 s ago."""
        if self._fx is not None and self._fx.label:
            return self._fx.label
        if self._last_fault_label and self.t - self._last_fault_label[1] < 1.0:
            return self._last_fault_label[0]
        return None

    def _relay_event(self, t: float, relay: str, stage: str, detail: str) -> None:
        label = self._event_label() or relay
        key = (label, relay, stage)
        n = self._relay_event_counts.get(key, 0) + 1
        self._relay_event_counts[key] = n
        if n <= _RELAY_EVENTS_MAX:
            self.timeline.record(t, label, stage, f"{relay}: {detail}")
        elif n == _RELAY_EVENTS_MAX + 1:
            # a chopper cycling for minutes would flood the timeline
            self.timeline.record(t, label, "note", f"{relay}: further {stage} events not recorded")

    def _check_relays(self, t: float, i_conv_pu: float, v_pu: float, f_hz: float) -> str | None:
        """Feed the trip relays one sample; returns the trip reason of the first that acts (None: none)."""
        for name, val, unit in (("converter_overcurrent", i_conv_pu, "pu"),
                                ("stator_differential", self.i_differential_pu, "pu"),
                                ("undervoltage", v_pu, "pu"), ("overvoltage", v_pu, "pu"),
                                ("underfrequency", f_hz, "Hz"), ("overfrequency", f_hz, "Hz")):
            r = self.relays[name]
            st = r.update(t, val)
            if st is None or st == "reset":
                continue
            what = f"{val:.3f} {unit} {'>' if r.above else '<'} {r.threshold:g} {unit}"
            if st == "detected" or r.pickup_t == t:
                self._relay_event(t, name, "detected", what)
            if st == "acted":
                reason = f"{_RELAY_TEXT[name]} {what} for {r.delay_s * 1e3:g} ms"
                self._relay_event(t, name, "protection", RELAYS[name][2] + f" ({reason})")
                return reason
        return None

    def _leg_fault_voltage(self, v_cmd: complex, i_r: complex) -> complex:
        """Rotor voltage (pu, synchronous frame) the RSC applies with one faulted IGBT (averaged over a PWM
        period): the pole voltages of the three legs (SVPWM common mode), the faulted leg's replaced by the
        DC rail it is clamped to (``igbt_short``; ``igbt_open``: the opposite rail, through the other device's
        diode, while the phase current needs the open device), then back to the space vector (the rotor's
        isolated neutral removes the common mode)."""
        k, device, kind = self._fx.leg
        rot = cmath.exp(1j * self.theta_slip)              # synchronous -> rotor frame
        vrf = v_cmd * rot
        ph = [(vrf * _A120 ** (-j)).real for j in range(3)]
        cm = -0.5 * (max(ph) + min(ph))
        pole = [x + cm for x in ph]
        e_half = self._vr_max() * math.sqrt(3.0) / (2.0 * self.m_max)    # V_dc / 2 in pu of the rotor base
        i_k = (i_r * rot * _A120 ** (-k)).real
        if kind == "igbt_short":
            pole[k] = e_half if device == "upper" else -e_half
        elif device == "upper" and i_k > 0.0:
            pole[k] = -e_half
        elif device == "lower" and i_k < 0.0:
            pole[k] = e_half
        v = (2.0 / 3.0) * (pole[0] + pole[1] * _A120 + pole[2] * _A120 * _A120)
        return v / rot

    def _key(self, omega_gen_rad_s: float) -> int:
        """Nearest speed-node index (for :meth:`closed_loop_matrices`)."""
        return int(round(self.p.omega_r_pu(omega_gen_rad_s) / self.bin))

    def _sampled_at(self, omega_gen_rad_s: float, crowbar: bool, net: tuple | None = None) -> _Sampled:
        """One-sample plant at this generator speed (cubic between the cached speed nodes); ``net``: a
        fault's source impedance."""
        w = self.p.omega_r_pu(omega_gen_rad_s)
        if net is None:
            return self._split(self._sampled_tables[crowbar](w))
        return self._split(self._fault_table("sampled", crowbar, net)(w))

    def _lifted_at(self, omega_gen_rad_s: float, n: int):
        """(F^n, G_n) at this generator speed (cubic between the cached speed nodes)."""
        m = self._lifted_table(n)(self.p.omega_r_pu(omega_gen_rad_s))
        return m[:NXI, :NXI], m[:NXI, NXI:]

    def _vr_max(self) -> float:
        return conv.converter_voltage_limit_pu(self.vdc, self.p.turns_ratio * self.p.v_ll_v, self.m_max)

    def _vc_max(self) -> float:
        return conv.converter_voltage_limit_pu(self.vdc, self.values["gsc.ac_voltage_v"], self.m_max)

    def _refs(self, x, vt: complex, te_gen_pu: float, lvrt_mode: bool, p_pi_pu: float):
        """Rotor- and filter-current references from torque, reactive and DC-link demands."""
        p = self.p
        i_s = complex(x[0], x[1])
        i_r = complex(x[2], x[3])
        vt_mag = abs(vt)
        vhat = vt / vt_mag if vt_mag > 1e-3 else 1.0 + 0j
        if lvrt_mode:
            psi = -1j * vt                                       # forced stator flux, ignores natural flux
            iq_total = self.lvrt.iq_ref(0.0)
        else:
            psi = p.ls * i_s + p.lm * i_r
            iq_total = self.q_ref / max(vt_mag, 0.05)
        psi_mag = max(abs(psi), 0.02)
        psihat = psi / psi_mag
        iq_gsc = 0.0
        if lvrt_mode and self.gsc_q_max > 0.0 and iq_total > 0.0:
            # GSC support fills what the RSC cannot deliver: all of the law while the crowbar blocks the RSC,
            # the part beyond the rotor-current limit otherwise (a fixed GSC share on top of the RSC's
            # forced-flux reference overshoots the law while the natural flux decays)
            if self.crowbar:
                iq_gsc = min(iq_total, self.gsc_q_max)
            else:
                i_par_wanted = (psi_mag + p.ls * iq_total) / p.lm
                iq_gsc = min(max(i_par_wanted - self.ir_lim, 0.0) * p.lm / p.ls, self.gsc_q_max)
        # stator reactive current (gen conv, capacitive +) -> rotor current along psi
        i_par = (psi_mag + p.ls * (iq_total - iq_gsc)) / p.lm
        i_par = max(-self.ir_lim, min(self.ir_lim, i_par))
        i_perp = te_gen_pu * p.ls / (p.lm * psi_mag)
        room = math.sqrt(max(self.ir_lim ** 2 - i_par ** 2, 0.0))
        i_perp = max(-room, min(room, i_perp))
        ir_ref = (i_par + 1j * i_perp) * psihat
        # GSC: active current for the DC link (rotor power feed-forward + PI) along v_t (drawn from the grid
        # > 0) within what the reactive current leaves of the rating; capacitive current leading it (+j)
        p_rotor_in = (complex(self.wr[0], self.wr[1]) * i_r.conjugate()).real
        i_act = (p_rotor_in + p_pi_pu) / max(vt_mag, 0.05)
        a_lim = math.sqrt(max(self.if_lim ** 2 - iq_gsc ** 2, 0.0))
        i_act = max(-a_lim, min(a_lim, i_act))
        if_ref = (i_act + 1j * iq_gsc) * vhat
        return ir_ref, if_ref

    def _dc_pi(self, dt: float, integrate: bool = True) -> float:
        err = self.vdc_ref - self.vdc
        if integrate:
            self.dc_int_w += self.dc_gains.ki * err * dt
        return (self.dc_gains.kp * err + self.dc_int_w) / self.p.s_base_va

    def reset(self, omega_gen_rad_s: float, torque_ref_nm: float, t_s: float = 0.0) -> dict:
        """Put every electrical state at its steady state for this speed and torque; returns the outputs."""
        self._reset_state()
        self.t = t_s
        key = omega_gen_rad_s
        wr = self.p.omega_r_pu(omega_gen_rad_s)
        f, g = self._closed_loop_from(self._sampled_at(omega_gen_rad_s, False), wr)
        te = torque_ref_nm / self.p.t_base_nm
        vth = self.grid.source_dq(t_s)
        xi = np.zeros(NXI)
        op = operating_point(self.p, 1.0 - wr, -te, -self.q_ref, complex(*vth))
        xi[0:2] = op["i_s"].real, op["i_s"].imag
        xi[2:4] = op["i_r"].real, op["i_r"].imag
        xi[10:12] = op["v_r"].real, op["v_r"].imag
        self.lvrt.reset(1.0)
        p_pi = 0.0
        inv = np.linalg.inv(np.eye(NXI) - f)
        for _ in range(60):
            x = xi[0:6]
            vt = self._vt(key, xi)
            self.wr = xi[10:12]
            ir_ref, if_ref = self._refs(x, vt, te, False, p_pi)
            e = np.array([vth[0], vth[1], ir_ref.real, ir_ref.imag, if_ref.real, if_ref.imag])
            new = inv @ (g @ e)
            p_r = (complex(new[10], new[11]) * complex(new[2], new[3]).conjugate()).real
            p_g = (complex(new[12], new[13]) * complex(new[4], new[5]).conjugate()).real
            p_pi += p_r - p_g
            done = np.max(np.abs(new - xi)) < 1e-12 and abs(p_r - p_g) < 1e-12
            xi = new
            if done:
                break
        self._set_xi(xi)
        self.dc_int_w = p_pi * self.p.s_base_va
        vt0 = self._vt(key, xi)
        self.lvrt.reset(abs(vt0))
        self.freq_meter.push(t_s, vt0)
        return self._outputs(omega_gen_rad_s, key)

    def _xi(self):
        return np.concatenate([self.x, self.zr, self.zf, self.wr, self.wc, self.vff])

    def _set_xi(self, xi):
        self.x = xi[0:6].copy()
        self.zr = xi[6:8].copy()
        self.zf = xi[8:10].copy()
        self.wr = xi[10:12].copy()
        self.wc = xi[12:14].copy()
        self.vff = xi[14:16].copy()

    def _vt(self, omega_gen_rad_s: float, xi=None, vth=None, crowbar: bool = False) -> complex:
        s = self._sampled_at(omega_gen_rad_s, crowbar, self._fx.net if self._fx is not None else None)
        if xi is None:
            xi = self._xi()
        if vth is None:
            vth = self.source_dq(self.t)
        u = np.array([vth[0], vth[1], xi[10], xi[11], xi[12], xi[13]])
        v = s.ct @ xi[0:6] + s.dt @ u
        return complex(v[0], v[1])

    # ------------------------------------------------------------------ stepping
    def check_step(self, dt_s: float, key: str = "controller.dt_s", source: str | None = None) -> int:
        """ConfigError unless ``dt_s`` is an integer multiple (>= 1) of the converter control period
        ``1 / rsc.sample_rate_hz``; returns the number of control samples per step."""
        try:
            check_multiple(key, dt_s, "the converter control period 1/rsc.sample_rate_hz", self.ts)
        except ConfigError as err:
            raise ConfigError(err.key, err.value, f"{err.allowed} s ({1.0 / self.ts:g} Hz): the electrical model "
                              "advances whole control samples", source) from None
        return int(round(dt_s / self.ts))

    def step(self, dt_s: float, omega_gen_rad_s: float, torque_ref_nm: float, t_s: float | None = None) -> dict:
        """Advance the electrical states from ``t_s`` (default: internal time) by ``dt_s``; return outputs.

        ``dt_s`` must be a whole number of converter control periods (``check_step``); anything else
        raises ``SimulationError`` (it used to advance ``round(dt/Ts) Ts`` silently).
        """
        if dt_s != self._dt_checked:
            ratio = dt_s / self.ts
            if not ratio >= 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
                raise SimulationError(f"GridInterface.step: dt_s = {dt_s!r} s at t = {self.t:.6f} s is not an integer "
                                      f"multiple of the converter control period {self.ts!r} s "
                                      f"({1.0 / self.ts:g} Hz); dt/Ts = {ratio:.6g}")
            self._dt_checked = dt_s
        if t_s is not None:
            self.t = t_s
        if self.faults:
            record_transitions(self.faults, self.timeline, self._t_prev_step, self.t, tuple(ELECTRICAL_KINDS_BY_NAME))
            self._t_prev_step = self.t
            self._prepare_faults(self.t)
        key = omega_gen_rad_s
        self._vt_end = None
        self._step_extremes = [math.inf, -math.inf, math.inf, -math.inf]
        n = max(1, int(round(dt_s / self.ts)))
        te = torque_ref_nm / self.p.t_base_nm
        if self.tripped:
            self.t += dt_s
            return self._outputs(omega_gen_rad_s, key)
        t_end = self.t + n * self.ts
        fx_end = self._fault_effects(t_end) if self.faults else None
        use_fast = (self.fast_enabled and not self.crowbar and not self.chopper and not self.lvrt.active
                    and (self._fx is None or self._fx.quiet) and (fx_end is None or fx_end.quiet)
                    and self.grid.is_quiet(self.t, t_end + self.ts) and self.t - self._last_event_t >= self.settle_s)
        done = False
        if use_fast:
            done = self._fast_step(key, n, te)
        if not done:
            self.mode = "detailed"
            self._detailed_steps(key, n, te)
        else:
            self.mode = "fast"
        self.t = t_end
        if self.faults and not self.tripped:
            self._prepare_faults(t_end)        # the outputs at t_end see the faults acting from there
        if not np.all(np.isfinite(self.x)):
            raise SimulationError(f"electrical state not finite at t = {self.t:.4f} s: x = {self.x}")
        return self._outputs(omega_gen_rad_s, key)

    def _fast_step(self, key: float, n: int, te: float) -> bool:
        m = self._lifted_table(n)(self.p.omega_r_pu(key))     # [[F^n, G_n], [H, D, 0]]
        xi0 = self._xi()
        vth = self.source_dq(self.t)
        z = np.empty(NXI + 6)
        z[:NXI] = xi0
        z[NXI], z[NXI + 1] = vth
        hv = m[NXI:, :NXI + 2]
        v0 = hv @ z[:NXI + 2]
        vt0 = complex(v0[0], v0[1])
        p_pi = self._dc_pi(0.0, integrate=False)
        ir_ref, if_ref = self._refs(self.x, vt0, te, False, p_pi)
        z[NXI + 2], z[NXI + 3], z[NXI + 4], z[NXI + 5] = ir_ref.real, ir_ref.imag, if_ref.real, if_ref.imag
        xi1 = m[:NXI] @ z
        vr_max, vc_max = 0.98 * self._vr_max(), 0.98 * self._vc_max()
        if (math.hypot(xi1[10], xi1[11]) > vr_max or math.hypot(xi1[12], xi1[13]) > vc_max
                or math.hypot(xi1[2], xi1[3]) > self.ir_lim * 1.05):
            return False
        # DC link, trapezoidal on the powers at both ends
        dt = n * self.ts
        p0 = (complex(xi0[12], xi0[13]) * complex(xi0[4], -xi0[5])).real - \
            (complex(xi0[10], xi0[11]) * complex(xi0[2], -xi0[3])).real
        p1 = (complex(xi1[12], xi1[13]) * complex(xi1[4], -xi1[5])).real - \
            (complex(xi1[10], xi1[11]) * complex(xi1[2], -xi1[3])).real
        cdc = self.cdc * (self._fx.cdc_factor if self._fx is not None else 1.0)
        energy = 0.5 * cdc * self.vdc ** 2 + 0.5 * (p0 + p1) * self.p.s_base_va * dt
        self.vdc = math.sqrt(max(2 * energy / cdc, 0.0))
        self._dc_pi(dt, integrate=True)
        self._set_xi(xi1)
        self.theta_slip = (self.theta_slip + (1.0 - self.p.omega_r_pu(key)) * self.p.omega_b * dt) % (2.0 * math.pi)
        z[:NXI] = xi1
        v1 = hv @ z[:NXI + 2]
        self._vt_end = complex(v1[0], v1[1])
        self.lvrt.measure(self.t + dt, abs(self._vt_end), dt)
        ir = math.hypot(xi1[2], xi1[3])
        self.peak_converter_current_pu = max(self.peak_converter_current_pu, ir)
        self.peak_rotor_current_pu = max(self.peak_rotor_current_pu, ir)
        self.p_chop_w = 0.0
        self.freq_meter.push(self.t + dt, self._vt_end)
        reason = self._check_relays(self.t + dt, ir, self.lvrt.fast.value, self.freq_meter.value)
        if reason is not None:
            self.t += dt
            self._trip(reason, None)
        elif self.vdc > self.vdc_trip:
            self._trip(f"DC over-voltage {self.vdc:.0f} V", "dc_overvoltage")
        return True

    def _trip(self, reason: str, relay: str | None):
        """Disconnect the turbine (stator breaker and converters open); ``relay``: the protection that acted,
        recorded in the timeline (None: already recorded by it)."""
        self.tripped = True
        self.trip_reason = f"{reason} at t = {self.t:.4f} s"
        log.warning("grid interface tripped: %s", self.trip_reason)
        if relay is not None:
            self._relay_event(self.t, relay, "protection", f"turbine trip ({reason})")
        self.x[:] = 0.0
        self.wr[:] = 0.0
        self.wc[:] = 0.0

    def _detailed_steps(self, key: float, n: int, te: float):
        ts = self.ts
        p = self.p
        kr, kf = self.rsc_gains, self.gsc_gains
        wr_pu = p.omega_r_pu(key)
        plants = {}
        lm, lr, ls = p.lm, p.lr, p.ls
        t_base = p.t_base_nm
        p0_w, pll_w, t_rated = self.p_noload_w, self.p_stray_rated_w, self.values["dfig.rated_torque_nm"]
        ext = self._step_extremes
        lf = self.lf
        sbase = p.s_base_va
        x = self.x
        wr = complex(self.wr[0], self.wr[1])
        wc = complex(self.wc[0], self.wc[1])
        zr = complex(self.zr[0], self.zr[1])
        zf = complex(self.zf[0], self.zf[1])
        vff = complex(self.vff[0], self.vff[1])
        a_ff = self.ff_alpha
        t = self.t
        lv = self.lvrt
        log_rows = self.event_log if self.log_events else None
        r_cb_w = self.r_cb * sbase
        fx = self._fx
        net = fx.net if fx is not None else None
        rot_in = {}
        cdc = self.cdc * (fx.cdc_factor if fx is not None else 1.0)
        dtheta = (1.0 - wr_pu) * p.omega_b * ts
        trace = self.trace if self.record_trace else None
        for _ in range(n):
            v_pos, v_neg, v_pre = self._source(t)
            vsrc = v_pos + v_neg
            s = plants.get(self.crowbar)
            if s is None:
                s = plants[self.crowbar] = self._sampled_at(key, self.crowbar, net)
            u = np.array([vsrc.real, vsrc.imag, wr.real, wr.imag, wc.real, wc.imag])
            vtv = s.ct @ x + s.dt @ u
            vt = complex(vtv[0], vtv[1])
            vt_mag = abs(vt)
            active = lv.measure(t, vt_mag, ts)
            f_hz = self.freq_meter.push(t, vt)
            if active and self._lvrt_start_t is None:
                self._lvrt_start_t = t
            if not active:
                self._lvrt_start_t = None
                self.relays["lvrt_curve"].release()
            i_s = complex(x[0], x[1])
            i_r = complex(x[2], x[3])
            i_f = complex(x[4], x[5])
            ir_mag = abs(i_r)
            # extremes at every control sample (the 50 Hz natural-flux ripple is not resolved by 10 ms samples)
            te_nm = -((ls * i_s + lm * i_r).conjugate() * i_s).imag * t_base
            tr = te_nm / t_rated
            pg_w = -(vt * (i_s + i_f).conjugate()).real * sbase - p0_w * vt_mag * vt_mag - pll_w * tr * tr  # inlined
            # loss_beyond_copper_w: this loop runs at 4 kHz
            if pg_w < ext[0]:
                ext[0] = pg_w
            if pg_w > ext[1]:
                ext[1] = pg_w
            if te_nm < ext[2]:
                ext[2] = te_nm
            if te_nm > ext[3]:
                ext[3] = te_nm
            if log_rows is not None and len(log_rows) < _EVENT_LOG_MAX:
                il = (i_s + i_f) * vt.conjugate()
                log_rows.append((t, abs(vsrc), vt_mag, il.imag / vt_mag if vt_mag > 1e-3 else 0.0,
                                 ir_mag, self.crowbar))
            was_cb = self.crowbar
            self.crowbar, self.chopper = lv.protection(t, ir_mag, self.vdc)
            if fx is not None and fx.rsc_blocked:
                self.crowbar = True                 # gates blocked: the rotor current flows in the crowbar
            if active or self.crowbar or self.chopper or (fx is not None and not fx.quiet):
                self._last_event_t = t
            self.peak_rotor_current_pu = max(self.peak_rotor_current_pu, ir_mag)
            if not self.crowbar:
                self.peak_converter_current_pu = max(self.peak_converter_current_pu, ir_mag)
            if fx is not None and fx.z_fault is not None:
                # current into the fault at the terminals (what the stator differential relay sees):
                # line current from the source (phasor through the grid impedance) minus the machine's
                self.i_differential_pu = abs((v_pre - vt) / complex(self.rl, self.ll) - (i_s + i_f))
            else:
                self.i_differential_pu = 0.0
            reason = self._check_relays(t, 0.0 if self.crowbar else ir_mag, lv.fast.value, f_hz)
            if reason is not None:
                self.t = t
                self._trip(reason, None)
                return
            if self._lvrt_start_t is not None:
                vcurve = curve_voltage(t - self._lvrt_start_t, self.lvrt_settings)
                st = self.relays["lvrt_curve"].update(t, lv.fast.value - (vcurve - 0.05))
                if st == "detected" or (st == "acted" and self.relays["lvrt_curve"].delay_s <= 0.0):
                    self._relay_event(t, "lvrt_curve", "detected", f"{lv.fast.value:.3f} pu, 0.05 pu below the "
                                      f"curve's {vcurve:.3f} pu")
                if st == "acted":
                    self.t = t
                    self._trip(f"under-voltage {lv.fast.value:.2f} pu below the ride-through curve", "lvrt_curve")
                    return
            if was_cb and not self.crowbar:
                zr = 0j
            # references
            self.wr[:] = (wr.real, wr.imag)
            err_v = self.vdc_ref - self.vdc
            p_pi = (self.dc_gains.kp * err_v + self.dc_int_w) / sbase
            ir_ref, if_ref = self._refs(x, vt, te, active, p_pi)
            if fx is not None and fx.gsc_blocked:
                # gates blocked with V_dc above the AC peak: the diode bridge stops conducting; modelled as the
                # filter current driven to zero (at the current loop's ~1 ms, shorter than the diodes' half cycle)
                if_ref = 0j
            # RSC
            if self.crowbar:
                wr_new = 0j
                zr = 0j
            else:
                e_r = ir_ref - i_r
                psi_r = lm * i_s + lr * i_r
                v_cmd = kr.kp * e_r + kr.ki * zr + 1j * (1.0 - wr_pu) * psi_r
                vmax = self._vr_max()
                if abs(v_cmd) > vmax:
                    v_cmd *= vmax / abs(v_cmd)
                else:
                    zr += ts * e_r
                wr_new = self._leg_fault_voltage(v_cmd, i_r) if fx is not None and fx.leg else v_cmd
            # GSC
            e_f = if_ref - i_f
            # small-signal filter only: a large voltage step (dip, recovery) or LVRT mode bypasses it, else
            # the lagging feed-forward drives the filter current and the DC link up at the voltage recovery
            if active or abs(vt - vff) > _FF_BYPASS_PU:
                vff = vt
            else:
                vff += a_ff * (vt - vff)
            v_cmd = vff - 1j * lf * i_f - kf.kp * e_f - kf.ki * zf
            vmax = self._vc_max()
            if abs(v_cmd) > vmax:
                v_cmd *= vmax / abs(v_cmd)
            else:
                zf += ts * e_f
            wc_new = v_cmd
            # plant over [t, t + ts] with the applied voltages (crowbar: rotor shorted through R_cb)
            if self.crowbar:
                u[2] = u[3] = 0.0
            x_new = s.phi @ x + s.gam @ u
            if v_neg:
                # the negative sequence rotates by -2 w_b Ts within the sample: its exact input matrix instead of
                # the hold (test_negative_sequence_stepping_error)
                g = rot_in.get(self.crowbar)
                if g is None:
                    g = rot_in[self.crowbar] = self._fault_table("rotating", self.crowbar, net)(wr_pu)
                x_new += g @ np.array([v_neg.real, v_neg.imag]) - s.gam[:, 0:2] @ np.array([v_neg.real, v_neg.imag])
            # DC link (trapezoid on the currents, applied voltages constant over the sample)
            ir1 = complex(x_new[2], x_new[3])
            if1 = complex(x_new[4], x_new[5])
            if self.crowbar:
                pr = 0.0
                self.e_crowbar_j += r_cb_w * 0.5 * (ir_mag * ir_mag + ir1.real ** 2 + ir1.imag ** 2) * ts
            else:
                pr = (wr * (0.5 * (i_r + ir1)).conjugate()).real
            pg = (wc * (0.5 * (i_f + if1)).conjugate()).real
            self.p_chop_w = conv.chopper_power_w(self.vdc, self.r_ch, self.chopper)
            self.e_chop_j += self.p_chop_w * ts
            if trace is not None:
                trace.append((t, vt, i_s, i_r, i_f, te_nm, self.vdc, self.crowbar, self.theta_slip, pg - pr))
            energy = 0.5 * cdc * self.vdc ** 2 + ((pg - pr) * sbase - self.p_chop_w) * ts
            self.vdc = math.sqrt(max(2 * energy / cdc, 0.0))
            self.dc_int_w += self.dc_gains.ki * err_v * ts
            x = x_new
            wr, wc = wr_new, wc_new
            t += ts
            self.theta_slip = (self.theta_slip + dtheta) % (2.0 * math.pi)
            if self.vdc > self.vdc_trip:
                self.x = x
                self.t = t
                self._trip(f"DC over-voltage {self.vdc:.0f} V", "dc_overvoltage")
                return
        self.x = x
        self.wr[:] = (wr.real, wr.imag)
        self.wc[:] = (wc.real, wc.imag)
        self.zr[:] = (zr.real, zr.imag)
        self.zf[:] = (zf.real, zf.imag)
        self.vff[:] = (vff.real, vff.imag)

    # ------------------------------------------------------------------ outputs
    def _outputs(self, omega_gen_rad_s: float, key: float) -> dict:
        p = self.p
        sb = p.s_base_va
        x = self.x
        i_s = complex(x[0], x[1])
        i_r = complex(x[2], x[3])
        i_f = complex(x[4], x[5])
        if self.tripped:
            vt = 0j
        elif self._vt_end is not None:
            vt = self._vt_end
        else:
            vt = self._vt(key, crowbar=self.crowbar)
        vt_mag = abs(vt)
        psi_s = p.ls * i_s + p.lm * i_r
        te_gen = -(psi_s.conjugate() * i_s).imag
        torque = te_gen * p.t_base_nm
        s_s = -(vt * i_s.conjugate())
        s_f = -(vt * i_f.conjugate())
        vr = 0j if self.crowbar else complex(self.wr[0], self.wr[1])
        p_rotor = -(vr * i_r.conjugate()).real
        p_mech = torque * omega_gen_rad_s
        p_extra = 0.0 if self.tripped else self.loss_beyond_copper_w(vt_mag, torque)
        p_grid = (s_s.real + s_f.real) * sb - p_extra
        ext = self._step_extremes
        i_line = i_s + i_f
        vhat = vt / vt_mag if vt_mag > 1e-3 else 1.0 + 0j
        rel = i_line * vhat.conjugate()
        return {
            "torque_em_nm": torque,
            "p_stator_w": s_s.real * sb, "q_stator_var": s_s.imag * sb,
            "p_gsc_w": s_f.real * sb, "q_gsc_var": s_f.imag * sb,
            "p_rotor_w": p_rotor * sb,
            "p_grid_w": p_grid, "q_grid_var": (s_s.imag + s_f.imag) * sb,
            # extremes over the step's control samples and its end (the model's own step, not the record's)
            "p_grid_min_w": min(ext[0], p_grid), "p_grid_max_w": max(ext[1], p_grid),
            "torque_em_min_nm": min(ext[2], torque), "torque_em_max_nm": max(ext[3], torque),
            "p_mech_w": p_mech, "p_loss_extra_w": p_extra, "p_chopper_w": self.p_chop_w,
            "v_grid_pu": vt_mag, "v_rms_pu": self.lvrt.rms.value,
            "v_source_pu": self.grid.magnitude_pu(self.t) if self._fx is None else abs(self._source(self.t)[2]),
            "frequency_hz": self.freq_meter.value, "i_differential_pu": self.i_differential_pu,
            "i_rotor_pu": abs(i_r), "i_rotor_a": abs(i_r) * p.i_base_rms / p.turns_ratio,
            "i_converter_pu": 0.0 if self.crowbar else abs(i_r), "e_crowbar_j": self.e_crowbar_j,
            "i_stator_pu": abs(i_s), "i_q_pu": rel.imag, "i_d_pu": -rel.real,
            "v_dc_v": self.vdc, "crowbar_on": self.crowbar, "chopper_on": self.chopper,
            "lvrt_active": self.lvrt.active, "tripped": self.tripped, "mode": self.mode,
            "slip": 1.0 - p.omega_r_pu(omega_gen_rad_s), "t_s": self.t,
        }
