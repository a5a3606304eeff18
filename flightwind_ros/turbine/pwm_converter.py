"""Switched two-level voltage-source converters (carrier PWM) driving the DFIG network, offline.

The averaged model (:mod:`.grid_interface`) applies, over each 250 us control sample, exactly the
voltage the controller asks for. Here each converter is a two-level, three-leg bridge whose poles
switch between ``0`` and ``V_dc`` against a triangular carrier, so the windings see the real
switched voltage and its harmonics. Used for harmonic studies at a small fixed step (2-10 us),
never in real time.

Modulator (:class:`CarrierModulator`)
-------------------------------------
* Carrier: triangle in [-1, 1], ``pwm.carrier_hz`` (2 kHz default), valley at t = 0.
* Reference of each leg normalised to ``V_dc / 2``; **space-vector PWM** by default, made the
  carrier-based way (min-max zero-sequence injection ``-(max + min)/2``, equivalent to centred
  space-vector modulation; linear up to ``|v| = V_dc/sqrt 3``, which is the voltage limit the
  averaged model uses), or plain **sinusoidal PWM** (linear up to ``V_dc/2``).
* **Regular sampling** (default): the reference is sampled at the controller instants and held;
  with ``pwm.updates_per_carrier = 2`` at the carrier peak *and* valley (asymmetric regular
  sampling, 4 kHz = the controller rate of the averaged model), with 1 at the valley (symmetric).
  The dq -> abc rotation of the held command uses the angle at the *middle* of the interval in
  which it is applied (the usual delay compensation), so each interval's volt-seconds equal the
  averaged model's. **Natural sampling**: the held dq command is rotated continuously (every
  step), as an analogue modulator would.
* Switching instants are exact: ``e = ref - carrier`` is linear inside a step (the step grid
  contains every carrier peak and valley), so the fraction of each step the upper switch
  conducts is ``(e0+ + e1+) / (|e0| + |e1|)``; the integrator sees the step-averaged voltage
  (no timing quantisation of the pulse edges).
* Optional **dead time** ``t_d`` (rounded to whole steps): with the leg current flowing out of the
  leg the rising edge is delayed (output = S AND S(t - t_d)), into the leg the falling edge
  (S OR S(t - t_d)); current sign taken at the controller sample.
* Three-wire windings (isolated neutral): the zero-sequence voltage drives no current, so only the
  space vector ``v = (2/3)(v_a + a v_b + a^2 v_c)`` (amplitude-invariant, the per-unit base of
  :mod:`.dfig`) enters the model; the -V_dc/2 pole offsets cancel in it.

Plant and frames
----------------
The plant is the averaged model's own network (``GridInterface.continuous_model``: Thevenin
source and line, DFIG stator and rotor, GSC filter; motor-convention currents), integrated
exactly (ZOH, ``expm``) over each step ``h`` in the grid-synchronous dq frame of :mod:`.dfig`.
The rotor converter's space vector is in the rotor frame and is brought to dq by
``e^{-j theta_slip}``, ``theta_slip = (1 - w_r) w_b t``; the GSC's is in the stator frame,
``e^{-j w_b t}``; phase currents are brought back the same way. The shaft speed is held (the
harmonic study is a steady operating point; 4653 kg m^2 on the HSS filters the torque ripple).

Control: the **same** sampled controller as the averaged model -- the controller rows of
``GridInterface._closed_loop_from`` (RSC complex-vector PI + decoupling with the IMC gains of
:func:`.converter.imc_current_pi`, GSC PI + filtered voltage feed-forward) and the references of
``GridInterface._refs`` -- fed by the switched model's currents sampled at the carrier peak/valley
(where the symmetric ripple crosses its mean). The terminal voltage the GSC feed-forward uses is
the local average (applied average converter voltages), as an anti-aliased measurement or PLL sees
it. DC link: held at the averaged model's value (``pwm.dc_link = held``).
Because the controller and plant are those of the averaged model, ``pwm.rsc = pwm.gsc = averaged``
reproduces :class:`GridInterface` exactly (test), and every difference is the PWM's.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from flightwind_ros.core.errors import SimulationError
from flightwind_ros.core.params import ConfigError, Param, ParamSchema, fail

log = logging.getLogger(__name__)

#: fewest integration steps per carrier period (pulse-edge accuracy is exact, but the ripple shape
#: and the state trajectory need the step well below the carrier period)
MIN_STEPS_PER_CARRIER = 20
#: smallest carrier / grid-frequency ratio accepted ("carrier >> fundamental")
MIN_CARRIER_RATIO = 20.0

A120 = complex(-0.5, math.sqrt(3.0) / 2.0)          # a = e^{j 2 pi / 3}
_PHASORS = np.array([1.0, A120.conjugate(), A120])   # phase k reference = Re(v conj(a^k))

PWM_PARAMS = [
    Param("pwm.carrier_hz", 2000.0, "triangular carrier frequency of both converters", "Hz", min=100.0, max=50000.0),
    Param("pwm.step_s", 5e-6, "integration step; adjusted down so that a whole number of steps fills each "
          "controller interval (>= 20 steps per carrier period required)", "s", min=1e-8, max=1e-3,
          min_exclusive=True),
    Param("pwm.modulation", "svpwm", "svpwm: carrier-based space vector (min-max injection, linear to V_dc/sqrt 3); "
          "spwm: sinusoidal (linear to V_dc/2)", choices=("svpwm", "spwm")),
    Param("pwm.sampling", "regular", "regular: reference sampled at each controller instant and held; natural: "
          "the held dq command rotated continuously", choices=("regular", "natural")),
    Param("pwm.updates_per_carrier", 2, "controller samples (reference updates) per carrier period: 2 = at peak "
          "and valley (asymmetric regular sampling), 1 = at the valley; controller rate = this x carrier", "",
          min=1, max=2),
    Param("pwm.dead_time_s", 0.0, "bridge dead time (0 = ideal switches); rounded to whole steps", "s",
          min=0.0, max=1e-4),
    Param("pwm.rsc", "switched", "rotor-side converter: switched, or averaged (validation)",
          choices=("switched", "averaged")),
    Param("pwm.gsc", "switched", "grid-side converter: switched, or averaged", choices=("switched", "averaged")),
    Param("pwm.dc_link", "held", "DC-link voltage: held at the averaged model's steady value", choices=("held",)),
]


def _check_pwm(v: dict) -> None:
    fc = v["pwm.carrier_hz"]
    steps = 1.0 / (fc * v["pwm.step_s"])
    if steps < MIN_STEPS_PER_CARRIER - 1e-9:
        fail("pwm.step_s", v["pwm.step_s"], f"too coarse for a {fc:g} Hz carrier: {steps:.1f} steps per carrier "
             f"period, at least {MIN_STEPS_PER_CARRIER} needed (step <= {1.0 / (fc * MIN_STEPS_PER_CARRIER):.3g} s)")
    td = v["pwm.dead_time_s"]
    if td > 0.0:
        if td < 0.5 * v["pwm.step_s"]:
            fail("pwm.dead_time_s", td, f"shorter than half a step (pwm.step_s = {v['pwm.step_s']:g} s): "
                 "use a smaller step or 0 for ideal switches")
        if td > 0.05 / fc:
            fail("pwm.dead_time_s", td, f"must be below 5 % of the carrier period ({0.05 / fc:.3g} s)")


PWM_SCHEMA = ParamSchema("pwm", PWM_PARAMS, checks=(_check_pwm,))


@dataclass(frozen=True)
class PWMSettings:
    """Validated modulator settings; ``steps`` = integration steps per controller interval."""

    carrier_hz: float
    updates_per_carrier: int
    steps: int
    modulation: str
    sampling: str
    dead_steps: int
    rsc: str
    gsc: str

    @classmethod
    def from_flat(cls, v: dict) -> "PWMSettings":
        fc, upc = v["pwm.carrier_hz"], int(v["pwm.updates_per_carrier"])
        interval = 1.0 / (fc * upc)
        steps = max(1, math.ceil(interval / v["pwm.step_s"] - 1e-9))
        if upc == 1 and steps % 2:
            steps += 1                     # the carrier peak sits mid-interval: it must be a step boundary
        h = interval / steps
        td = v["pwm.dead_time_s"]
        return cls(carrier_hz=fc, updates_per_carrier=upc, steps=steps, modulation=v["pwm.modulation"],
                   sampling=v["pwm.sampling"], dead_steps=int(round(td / h)) if td > 0 else 0,
                   rsc=v["pwm.rsc"], gsc=v["pwm.gsc"])

    @classmethod
    def from_values(cls, values: dict | None = None, source: str | None = None) -> "PWMSettings":
        return cls.from_flat(PWM_SCHEMA.validate(values or {}, source=source))

    @property
    def interval_s(self) -> float:
        """Controller interval (time between reference updates), s."""
        return 1.0 / (self.carrier_hz * self.updates_per_carrier)

    @property
    def step_s(self) -> float:
        return self.interval_s / self.steps

    @property
    def dead_time_s(self) -> float:
        return self.dead_steps * self.step_s


def carrier_nodes(steps: int, updates_per_carrier: int, interval_index: int) -> np.ndarray:
    """Carrier value (-1 .. 1) at the ``steps + 1`` step boundaries of controller interval ``interval_index``.

    Valley at t = 0; with 2 updates per carrier the even intervals rise and the odd ones fall.
    """
    j = np.arange(steps + 1) / steps
    if updates_per_carrier == 2:
        up = -1.0 + 2.0 * j
        return up if interval_index % 2 == 0 else -up
    return 1.0 - 4.0 * np.abs(j - 0.5)


def on_fractions(e_nodes: np.ndarray) -> np.ndarray:
    """Fraction of each step during which ``e`` (linear inside the step, values at the step boundaries
    along the last axis) is positive: ``(e0+ + e1+) / (|e0| + |e1|)`` (0.5 where e is 0 throughout)."""
    e0, e1 = e_nodes[..., :-1], e_nodes[..., 1:]
    den = np.abs(e0) + np.abs(e1)
    num = np.maximum(e0, 0.0) + np.maximum(e1, 0.0)
    return np.where(den > 0.0, num / np.where(den > 0.0, den, 1.0), 0.5)


def zero_sequence_injection(m: np.ndarray) -> np.ndarray:
    """Min-max (centred space-vector) zero-sequence added to three leg references (axis 0)."""
    return m - 0.5 * (m.max(axis=0) + m.min(axis=0))


class CarrierModulator:
    """One two-level three-leg bridge: leg references -> per-step on-fractions and output voltages.

    ``steps`` steps per controller interval, ``updates_per_carrier`` intervals per carrier period.
    """

    def __init__(self, steps: int, updates_per_carrier: int = 2, modulation: str = "svpwm", dead_steps: int = 0):
        if updates_per_carrier not in (1, 2):
            raise ValueError("updates_per_carrier must be 1 or 2")
        if updates_per_carrier == 1 and steps % 2:
            raise ValueError("with one update per carrier the step count per interval must be even")
        self.steps, self.upc, self.modulation, self.dead_steps = steps, updates_per_carrier, modulation, dead_steps
        self._carriers = [carrier_nodes(steps, updates_per_carrier, k) for k in (0, 1)]
        self._prev = np.zeros((3, dead_steps))
        self.overmodulated = 0          # intervals in which a leg reference was clipped to +-1
        # (leg 0-2, "upper"/"lower", "short"/"open"): one IGBT shorted (conducting always) or stuck open
        self.device_fault: tuple | None = None

    def reset(self) -> None:
        self._prev[:] = 0.0
        self.overmodulated = 0

    def fractions(self, m_nodes: np.ndarray, interval_index: int, leg_current=None) -> np.ndarray:
        """On-fractions (3, steps) of the upper switches for leg references ``m_nodes`` (3, steps + 1),
        normalised to V_dc/2, at the step boundaries of the interval (a (3,) array = held reference).
        ``leg_current`` (3,) = sign of each leg's output current, for the dead time."""
        m = np.asarray(m_nodes, float)
        if m.ndim == 1:
            m = m[:, None]
        if self.modulation == "svpwm":
            m = zero_sequence_injection(m)
        if np.any(np.abs(m) > 1.0):
            self.overmodulated += 1
            m = np.clip(m, -1.0, 1.0)
        e = m - self._carriers[interval_index % 2][None, :]
        fr = on_fractions(e)
        k = self.dead_steps
        if k:
            shifted = np.concatenate([self._prev, fr], axis=1)[:, :self.steps]
            self._prev = np.concatenate([self._prev, fr], axis=1)[:, -k:].copy()
            out_pos = np.asarray(leg_current if leg_current is not None else np.ones(3), float)[:, None] > 0.0
            fr = np.where(out_pos, np.minimum(fr, shifted), np.maximum(fr, shifted))
        if self.device_fault is not None:
            fr = self._faulted(fr, leg_current)
        return fr

    def _faulted(self, fr: np.ndarray, leg_current) -> np.ndarray:
        """The faulted leg's on-fractions: a shorted device holds the pole on its rail (the other device's
        gate pulses would shoot through; the rail wins); an open device cannot carry its polarity, so while
        the leg current needs it the other device's antiparallel diode puts the pole on the other rail."""
        leg, device, kind = self.device_fault
        fr = fr.copy()
        if kind == "short":
            fr[leg] = 1.0 if device == "upper" else 0.0
            return fr
        if leg_current is None:
            raise ValueError("an open-device fault needs the leg currents (their sign at the interval start)")
        i = float(np.asarray(leg_current, float)[leg])
        if device == "upper" and i > 0.0:
            fr[leg] = 0.0
        elif device == "lower" and i < 0.0:
            fr[leg] = 1.0
        return fr

    @staticmethod
    def space_vector(fr: np.ndarray, v_dc: float) -> np.ndarray:
        """Step-averaged output space vector (complex, volts peak phase, amplitude-invariant) of on-fractions."""
        return (2.0 / 3.0) * v_dc * (fr[0] + A120 * fr[1] + A120.conjugate() * fr[2])

    @staticmethod
    def pole_voltages(fr: np.ndarray, v_dc: float) -> np.ndarray:
        """Step-averaged leg voltages (3, n) against the DC-link midpoint, V."""
        return (fr - 0.5) * v_dc

    @staticmethod
    def phase_voltages(fr: np.ndarray, v_dc: float) -> np.ndarray:
        """Step-averaged phase-to-neutral voltages (3, n) of a balanced star load with isolated neutral, V."""
        v0 = (fr - 0.5) * v_dc
        return v0 - v0.mean(axis=0, keepdims=True)


def leg_references(v_volts, v_dc: float) -> np.ndarray:
    """Leg references (3, ...) normalised to V_dc/2 of a phase-voltage space vector (complex, V peak)."""
    v = np.asarray(v_volts, complex)
    return (2.0 / v_dc) * np.real(v[None, ...] * _PHASORS.reshape((3,) + (1,) * v.ndim))


def modulate_open_loop(reference, v_dc: float, duration_s: float, settings: PWMSettings, current=None,
                       device_fault: tuple | None = None):
    """Modulate a given phase-voltage space vector ``reference(t) -> complex V`` (open loop).

    Regular sampling holds ``reference`` at each interval's middle (delay-compensated sample);
    natural sampling evaluates it at every step boundary. ``current(t) -> complex`` (optional) is the
    output-current space vector whose phase signs, at each interval start, steer the dead time (and an
    open device, ``device_fault`` = (leg, "upper"/"lower", "short"/"open"), see :class:`CarrierModulator`).
    Returns ``(t_start_s, fractions (3, n))`` with one column per step starting at ``t_start_s``.
    """
    mod = CarrierModulator(settings.steps, settings.updates_per_carrier, settings.modulation, settings.dead_steps)
    mod.device_fault = device_fault
    ts, h, n = settings.interval_s, settings.step_s, settings.steps
    k_total = int(round(duration_s / ts))
    cols = []
    for k in range(k_total):
        t0 = k * ts
        if settings.sampling == "regular":
            m = leg_references(reference(t0 + 0.5 * ts), v_dc)
        else:
            m = leg_references(reference(t0 + h * np.arange(n + 1)), v_dc)
        i_leg = leg_references(current(t0), 2.0) if current is not None else None
        cols.append(mod.fractions(m, k, i_leg))
    fr = np.concatenate(cols, axis=1)
    return h * np.arange(fr.shape[1]), fr


def analytic_sidebands(carrier_hz: float, f0_hz: float, shift_hz: float = 0.0, m_max: int = 2, n_max: int = 5):
    """Frequencies of the three-phase carrier-PWM current/voltage lines ``m f_c + n f_0``.

    A leg's spectrum has lines at ``m f_c + n f_0`` (Black 1953; Holmes & Lipo 2003, ch. 3); in a
    three-wire winding the phase shift ``-2 pi n / 3`` of leg b makes ``n = 0 mod 3`` zero-sequence
    (no current: the carrier itself and its ``+-3 f_0`` sidebands vanish), ``n = 1 mod 3`` a positive
    and ``n = 2 mod 3`` a negative sequence. ``f0_hz`` is the signed fundamental of the converter's
    own frame (rotor side: slip frequency ``s f_s``, negative above synchronism); the line then sits
    at the complex frequency ``+-(m f_c + n f_0)`` there and at that ``+ shift_hz`` in a frame
    turning at ``shift_hz`` against it (rotor -> stator: ``shift_hz = (1 - s) f_s``).
    Returns a list of dicts ``{m, n, sequence, f_own_hz, f_hz}`` (physical frequencies >= 0).
    """
    out = []
    for m in range(1, m_max + 1):
        for n in range(-n_max, n_max + 1):
            if n % 3 == 0:
                continue
            seq = 1 if n % 3 == 1 else -1
            f_complex = seq * (m * carrier_hz + n * f0_hz)
            out.append({"m": m, "n": n, "sequence": "positive" if seq > 0 else "negative",
                        "f_own_hz": abs(f_complex), "f_hz": abs(f_complex + shift_hz)})
    return out


def _zoh(a: np.ndarray, b: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = a.shape[0], b.shape[1]
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a
    big[:n, n:] = b
    e = scipy.linalg.expm(big * h)
    return e[:n, :n], e[:n, n:]


class SwitchedGridInterface:
    """The averaged model's network and controllers with switched (PWM) converters, at a small step.

    ``gi`` is a :class:`~flightwind_ros.turbine.grid_interface.GridInterface` whose controller rate
    equals ``updates_per_carrier x carrier_hz`` (see :meth:`from_config`). ``rsc_mod.device_fault`` =
    (leg, "upper"/"lower", "short"/"open") runs it with one rotor-side IGBT shorted or stuck open
    (:meth:`CarrierModulator._faulted`); the controller then needs more than the linear voltage range
    sooner, which :meth:`run` reports as a SimulationError.
    """

    def __init__(self, gi, settings: PWMSettings):
        self.gi, self.s = gi, settings
        ts = settings.interval_s
        if abs(gi.ts - ts) > 1e-9 * ts:
            raise ConfigError("pwm.carrier_hz", settings.carrier_hz,
                              f"the controller samples at rsc.sample_rate_hz = {1.0 / gi.ts:g} Hz; with "
                              f"pwm.updates_per_carrier = {settings.updates_per_carrier} the carrier must be "
                              f"{1.0 / (gi.ts * settings.updates_per_carrier):g} Hz (use from_config, which sets the "
                              "controller rate from the carrier)")
        f_grid = gi.p.f_hz
        if settings.carrier_hz < MIN_CARRIER_RATIO * f_grid:
            raise ConfigError("pwm.carrier_hz", settings.carrier_hz,
                              f"must be >= {MIN_CARRIER_RATIO:g} x the {f_grid:g} Hz fundamental "
                              f"({MIN_CARRIER_RATIO * f_grid:g} Hz) for a carrier-PWM harmonic study")
        v = gi.values
        if v["grid.dip.enabled"] or v["grid.freq.enabled"]:
            key = "grid.dip.enabled" if v["grid.dip.enabled"] else "grid.freq.enabled"
            raise ConfigError(key, True, "the switched harmonic study is a steady operating point: disable "
                              "grid dips and frequency events (LVRT is the averaged model's job)")
        p = gi.p
        self.v_base_rotor = p.turns_ratio * p.v_base_peak                 # V peak phase per referred pu
        self.v_base_gsc = math.sqrt(2.0 / 3.0) * v["gsc.ac_voltage_v"]   # V peak phase per pu (GSC side)
        self.rsc_mod = CarrierModulator(settings.steps, settings.updates_per_carrier, settings.modulation,
                                        settings.dead_steps)
        self.gsc_mod = CarrierModulator(settings.steps, settings.updates_per_carrier, settings.modulation,
                                        settings.dead_steps)

    @classmethod
    def from_config(cls, path=None, overrides: dict | None = None):
        """Build from one ros__parameters file holding grid-interface keys and (optionally) ``pwm.*`` keys.

        The controller rate ``rsc.sample_rate_hz`` is set to ``updates_per_carrier x carrier_hz`` (a
        change from the file is logged). Returns ``(switched_model, averaged_grid_interface)``.
        """
        from flightwind_ros.core.params import read_ros_params
        from flightwind_ros.core.paths import config_path
        from flightwind_ros.turbine.grid_interface import DEFAULT_CONFIG, GridInterface

        path = config_path(*DEFAULT_CONFIG) if path is None else path
        values = read_ros_params(path)
        if overrides:
            values.update(overrides)
        pwm_vals = {k: val for k, val in values.items() if k.startswith("pwm.")}
        gi_vals = {k: val for k, val in values.items() if not k.startswith("pwm.")}
        src = str(path) if not overrides else f"{path} (with overrides)"
        settings = PWMSettings.from_values(pwm_vals, source=src)
        f_grid = float(gi_vals.get("dfig.frequency_hz", 50.0))
        if settings.carrier_hz < MIN_CARRIER_RATIO * f_grid:
            raise ConfigError("pwm.carrier_hz", settings.carrier_hz,
                              f"must be >= {MIN_CARRIER_RATIO:g} x the {f_grid:g} Hz fundamental "
                              f"({MIN_CARRIER_RATIO * f_grid:g} Hz) for a carrier-PWM harmonic study", src)
        rate = settings.carrier_hz * settings.updates_per_carrier
        old = gi_vals.get("rsc.sample_rate_hz")
        if old is not None and abs(float(old) - rate) > 1e-9 * rate:
            log.info("controller rate set to %g Hz (%d x %g Hz carrier) instead of rsc.sample_rate_hz = %g Hz",
                     rate, settings.updates_per_carrier, settings.carrier_hz, float(old))
        td = float(pwm_vals.get("pwm.dead_time_s", 0.0))
        if td > 0 and abs(settings.dead_time_s - td) > 0.01 * td:
            log.info("dead time %.3g us rounded to %d steps of %.3g us = %.3g us", td * 1e6, settings.dead_steps,
                     settings.step_s * 1e6, settings.dead_time_s * 1e6)
        gi_vals["rsc.sample_rate_hz"] = rate
        gi = GridInterface({**gi_vals, "sim.log_events": False}, source=src)
        return cls(gi, settings), gi

    # ------------------------------------------------------------------ run
    def run(self, omega_gen_rad_s: float, torque_ref_nm: float, duration_s: float, record_s: float,
            progress=None) -> dict:
        """Start from the averaged steady state, run ``duration_s`` and return the last ``record_s``.

        Returns a dict of arrays on the uniform step grid (times in s from the start): ``t_s``;
        dq-frame motor-convention currents ``i_s``, ``i_r``, ``i_f`` (complex pu); the step-averaged
        applied voltages ``v_r`` (rotor frame, referred pu), ``v_c`` (stator frame, pu); torque
        ``torque_pu`` (motor convention), the slip and frame angles' rates, and the averaged steady
        state ``averaged`` (GridInterface outputs plus its dq currents) for comparison.
        """
        gi, st = self.gi, self.s
        p = gi.p
        ts, n, h = st.interval_s, st.steps, st.step_s
        wr = p.omega_r_pu(omega_gen_rad_s)
        w_slip = (1.0 - wr) * p.omega_b          # rotor frame vs dq frame, rad/s
        w_s = p.omega_b                          # dq frame vs stator frame, rad/s
        averaged = gi.reset(omega_gen_rad_s, torque_ref_nm)
        xi = gi._xi()
        averaged = dict(averaged, i_s=complex(xi[0], xi[1]), i_r=complex(xi[2], xi[3]), i_f=complex(xi[4], xi[5]),
                        v_r=complex(xi[10], xi[11]), v_c=complex(xi[12], xi[13]))
        sampled = gi._sampled_at(omega_gen_rad_s, False)
        f_cl, g_cl = gi._closed_loop_from(sampled, wr)
        f_ctrl, g_ctrl = f_cl[6:], g_cl[6:]
        a, b, ct, dt = gi.continuous_model(wr)
        phi, gam = _zoh(a, b, h)
        # lifted over one interval: x_n = phi^n x_0 + sum phi^(n-1-i) gam u_i
        pw = [np.eye(6)]
        for _ in range(n):
            pw.append(phi @ pw[-1])
        g_lift = np.hstack([pw[n - 1 - i] @ gam for i in range(n)])          # (6, 6n)
        phi_n = pw[n]
        te = torque_ref_nm / p.t_base_nm
        vdc = gi.vdc
        vth = gi.grid.source_dq(0.0)
        k_total = int(round(duration_s / ts))
        k_rec = min(k_total, int(round(record_s / ts)))
        k0_rec = k_total - k_rec
        mid = np.exp(1j * (np.arange(n) + 0.5) * h * np.array([[-w_slip], [-w_s]]))   # per-step dq rotation
        nodes_slip = np.exp(1j * np.arange(n + 1) * h * w_slip)
        nodes_s = np.exp(1j * np.arange(n + 1) * h * w_s)
        x_rec = np.empty((k_rec, 6))
        u_rec = np.empty((k_rec, n, 6))
        u = np.empty((n, 6))
        u[:, 0], u[:, 1] = vth
        self.rsc_mod.reset()
        self.gsc_mod.reset()
        vr_max, vc_max = gi._vr_max(), gi._vc_max()
        dc_pi = (gi.dc_gains.kp * (gi.vdc_ref - vdc) + gi.dc_int_w) / p.s_base_va
        report = max(1, k_total // 10)
        for k in range(k_total):
            t0 = k * ts
            x = xi[:6]
            # measured terminal voltage: the local average (applied average converter voltages)
            uv = np.array([vth[0], vth[1], xi[10], xi[11], xi[12], xi[13]])
            vtv = sampled.ct @ x + sampled.dt @ uv
            gi.wr[:] = xi[10:12]
            ir_ref, if_ref = gi._refs(x, complex(vtv[0], vtv[1]), te, False, dc_pi)
            e = np.array([vth[0], vth[1], ir_ref.real, ir_ref.imag, if_ref.real, if_ref.imag])
            ctrl = f_ctrl @ xi + g_ctrl @ e
            if math.hypot(ctrl[4], ctrl[5]) > vr_max or math.hypot(ctrl[6], ctrl[7]) > vc_max:
                raise SimulationError(
                    f"converter voltage command beyond the linear range at t = {t0:.4f} s: |v_r| = "
                    f"{math.hypot(ctrl[4], ctrl[5]):.3f} pu (limit {vr_max:.3f}), |v_c| = "
                    f"{math.hypot(ctrl[6], ctrl[7]):.3f} pu (limit {vc_max:.3f}); choose a milder operating point")
            v_r_dq = complex(xi[10], xi[11])
            v_c_dq = complex(xi[12], xi[13])
            rot_slip = complex(math.cos(w_slip * t0), math.sin(w_slip * t0))
            rot_s = complex(math.cos(w_s * t0), math.sin(w_s * t0))
            # rotor-side converter (rotor frame)
            if st.rsc == "switched":
                if st.sampling == "regular":
                    ref = v_r_dq * rot_slip * complex(math.cos(w_slip * 0.5 * ts), math.sin(w_slip * 0.5 * ts))
                else:
                    ref = v_r_dq * rot_slip * nodes_slip
                i_leg = (leg_references(complex(x[2], x[3]) * rot_slip, 2.0)
                         if st.dead_steps or self.rsc_mod.device_fault else None)
                fr = self.rsc_mod.fractions(leg_references(ref * self.v_base_rotor, vdc), k, i_leg)
                vr_steps = CarrierModulator.space_vector(fr, vdc) / self.v_base_rotor * rot_slip.conjugate() * mid[0]
                u[:, 2], u[:, 3] = vr_steps.real, vr_steps.imag
            else:
                u[:, 2], u[:, 3] = xi[10], xi[11]
            # grid-side converter (stator frame); its output current is -i_f
            if st.gsc == "switched":
                if st.sampling == "regular":
                    ref = v_c_dq * rot_s * complex(math.cos(w_s * 0.5 * ts), math.sin(w_s * 0.5 * ts))
                else:
                    ref = v_c_dq * rot_s * nodes_s
                i_leg = leg_references(-complex(x[4], x[5]) * rot_s, 2.0) if st.dead_steps else None
                fr = self.gsc_mod.fractions(leg_references(ref * self.v_base_gsc, vdc), k, i_leg)
                vc_steps = CarrierModulator.space_vector(fr, vdc) / self.v_base_gsc * rot_s.conjugate() * mid[1]
                u[:, 4], u[:, 5] = vc_steps.real, vc_steps.imag
            else:
                u[:, 4], u[:, 5] = xi[12], xi[13]
            if k >= k0_rec:
                x_rec[k - k0_rec] = x
                u_rec[k - k0_rec] = u
            x_new = phi_n @ x + g_lift @ u.ravel()
            xi = np.concatenate([x_new, ctrl])
            if not np.all(np.isfinite(x_new)):
                raise SimulationError(f"switched-model state not finite at t = {t0 + ts:.5f} s: x = {x_new}")
            if progress is not None and (k + 1) % report == 0:
                progress((k + 1) / k_total)
        # every step's state, batched: X_j = phi^j x_0 + sum_{i<j} phi^(j-1-i) gam u_i  (j = 0 .. n-1)
        p_stack = np.stack(pw[:n])                                                 # (n, 6, 6)
        t_blk = np.zeros((n * 6, n * 6))
        for j in range(1, n):
            for i in range(j):
                t_blk[6 * j:6 * j + 6, 6 * i:6 * i + 6] = pw[j - 1 - i] @ gam
        xs = np.einsum("jab,kb->kja", p_stack, x_rec) + (u_rec.reshape(k_rec, n * 6) @ t_blk.T).reshape(k_rec, n, 6)
        xs = xs.reshape(-1, 6)
        us = u_rec.reshape(-1, 6)
        t = k0_rec * ts + h * np.arange(xs.shape[0])
        i_s = xs[:, 0] + 1j * xs[:, 1]
        i_r = xs[:, 2] + 1j * xs[:, 3]
        i_f = xs[:, 4] + 1j * xs[:, 5]
        psi_s = p.ls * i_s + p.lm * i_r
        t_mid = t + 0.5 * h
        return {
            "t_s": t, "step_s": h, "i_s": i_s, "i_r": i_r, "i_f": i_f,
            "v_r_rotor": (us[:, 2] + 1j * us[:, 3]) * np.exp(1j * w_slip * t_mid),
            "v_c_stator": (us[:, 4] + 1j * us[:, 5]) * np.exp(1j * w_s * t_mid),
            "torque_pu": np.imag(np.conj(psi_s) * i_s),
            "w_slip_rad_s": w_slip, "w_s_rad_s": w_s, "v_dc_v": vdc, "averaged": averaged,
            "overmodulated_intervals": {"rsc": self.rsc_mod.overmodulated, "gsc": self.gsc_mod.overmodulated},
        }


def phase_currents(z: np.ndarray, t_s: np.ndarray, w_frame_rad_s: float) -> np.ndarray:
    """Phase values (3, n) of dq-frame space vectors ``z`` seen in a frame turning ``w_frame_rad_s``
    slower than dq (stator: w_b; rotor: (1 - w_r) w_b): ``x_k = Re(z e^{j w t} conj(a^k))``."""
    zz = np.asarray(z) * np.exp(1j * w_frame_rad_s * np.asarray(t_s))
    return np.real(zz[None, :] * _PHASORS[:, None])
