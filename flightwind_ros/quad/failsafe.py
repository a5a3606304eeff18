"""The flight controller's failsafe: detection of a failed motor, a lost GPS, a lost link and a critical
battery from what an autopilot measures, and the responses hold, land and descend with attitude only.

It runs at the position-loop rate inside :meth:`.controller.QuadController.step` and never reads the fault
schedule. Its inputs:

- **motor failure**: the controller's own four throttle commands. After one rotor loses a fraction 1 − η of
  its thrust, the attitude loop holds the attitude by asking that rotor for T/η: its command rises above the
  others' (at hover, Ω ∝ 1/√η: +20 % for η = 0.7) and stays there, whereas manoeuvres move the commands
  differentially for fractions of a second. Detected when the low-pass (``motor.filter_s``) of
  uᵢ − mean(u_j, j ≠ i) stays above ``motor.threshold`` for ``motor.persist_s``. This needs no ESC
  telemetry (an ESC reporting rotor speed or current would detect earlier; none is modelled);
- **GPS loss**: the measurement epoch of the last fix the estimator received (:meth:`Failsafe.gps_received`);
- **link loss**: the sample time of the last setpoint received (:meth:`Failsafe.setpoint_received`);
- **battery critical**: the controller's filtered battery voltage against ``battery.critical_cell_v`` × cells.

Responses (a mode, highest priority first: ``landed`` > ``land`` / ``descend`` > ``hold`` > ``normal``):

- **hold**: position hold at the point where the failsafe engaged (velocity 0, the last heading);
- **land**: hold the horizontal point and lower the altitude set-point at ``land.rate_m_s``; landed (motors
  off, disarmed) when the estimated vertical speed stays below ``land.still_m_s`` for ``land.detect_s``
  while the set-point is at least ``land.ground_margin_m`` under the estimate and the collective thrust
  command is below ``land.thrust_fraction`` of the weight (the ground holds the vehicle up; PX4's land
  detector judges low thrust and no vertical motion the same way);
- **descend** (attitude only): no horizontal position loop — the horizontal error and velocity error are
  zeroed every sample and the horizontal integrators cleared, so the commanded attitude is level — and the
  altitude set-point lowered at ``descend.rate_m_s``; a ``land`` while GPS is lost becomes this.

A hold for link or GPS loss ends (``recovered``) when setpoints or fixes return; a landing never aborts.
Every decision is written to :attr:`Failsafe.timeline` under the failsafe's own names
(``failsafe.motor``, ``failsafe.gps``, ``failsafe.link``, ``failsafe.battery``, ``failsafe.ground``,
``failsafe.land``) with its time: ``detected`` and ``failsafe`` (the response engaged), ``recovered``, and
``note`` for the ground contact (``failsafe.ground``) and the touchdown (``failsafe.land``: motors off).
"""
from __future__ import annotations

import math
from typing import Mapping

from flightwind_ros.core.faults import FaultTimeline
from flightwind_ros.core.params import Param

FAILSAFE_PARAMS = [
    Param("failsafe.enabled", False, "run the failsafe (off: the reference is flown whatever happens; the fault "
          "scenarios switch it on)"),
    Param("failsafe.motor.threshold", 0.06, "throttle asymmetry uᵢ − mean(others), low-passed, that counts as "
          "a failed rotor", "", min=0.005, max=1.0),
    Param("failsafe.motor.filter_s", 0.2, "time constant of the asymmetry low-pass", "s", min=0.0, max=10.0),
    Param("failsafe.motor.persist_s", 0.3, "the asymmetry must last this long", "s", min=0.0, max=60.0),
    Param("failsafe.motor.action", "land", "response to a failed motor", choices=("land", "hold", "none")),
    Param("failsafe.gps.timeout_s", 1.5, "no fix measured for this long = GPS lost (must exceed the receiver's "
          "latency + period)", "s", min=0.05, max=600.0),
    Param("failsafe.gps.action", "hold", "response to a lost GPS: hold on the dead-reckoned estimate, or "
          "descend with attitude only", choices=("hold", "descend", "none")),
    Param("failsafe.link.timeout_s", 0.5, "no setpoint received for this long = link lost", "s",
          min=0.01, max=600.0),
    Param("failsafe.link.hold_s", 5.0, "hold this long after a link loss, then land", "s", min=0.0, max=3600.0),
    Param("failsafe.battery.critical_cell_v", 3.3, "filtered pack voltage / cells below this = battery "
          "critical", "V", min=2.5, max=4.2),
    Param("failsafe.battery.persist_s", 1.0, "the low voltage must last this long", "s", min=0.0, max=600.0),
    Param("failsafe.land.rate_m_s", 0.5, "descent rate of a landing", "m/s", min=0.05, max=5.0),
    Param("failsafe.land.still_m_s", 0.3, "landed: estimated vertical speed below this ...", "m/s",
          min=0.001, max=2.0),
    Param("failsafe.land.thrust_fraction", 0.5, "... the collective thrust command below this fraction of the "
          "weight (the ground carries the rest) ...", "", min=0.05, max=0.95),
    Param("failsafe.land.detect_s", 0.3, "... for this long ...", "s", min=0.0, max=60.0),
    Param("failsafe.land.ground_margin_m", 0.15, "... with the altitude set-point this far below the estimate",
          "m", min=0.01, max=10.0),
    Param("failsafe.descend.rate_m_s", 0.5, "descent rate with attitude only", "m/s", min=0.05, max=5.0),
]

MODES = ("normal", "hold", "land", "descend", "landed")


class Failsafe:
    """Failsafe state machine of one flight controller (see the module docstring).

    ``p``: the controller's flat parameters (``failsafe.*`` keys); ``cells``: the pack's cell count;
    ``dt_s``: the position-loop period. Times in s of the controller's clock, positions world ENU (m).
    """

    def __init__(self, p: Mapping, cells: int, dt_s: float, weight_n: float,
                 timeline: FaultTimeline | None = None):
        # a dict built without the schema (older callers) gets the declared defaults
        self.p = {q.name[len("failsafe."):]: p.get(q.name, q.default) for q in FAILSAFE_PARAMS}
        self.enabled = bool(self.p["enabled"])
        self.cells = int(cells)
        self.weight_n = float(weight_n)
        self.dt_s = float(dt_s)
        tau = self.p["motor.filter_s"]
        self._a_motor = 1.0 - math.exp(-dt_s / tau) if tau > 0 else 1.0
        self.timeline = timeline if timeline is not None else FaultTimeline("quad_controller")
        self.reset()

    def reset(self, t_s: float = 0.0) -> None:
        """Normal flight; setpoint and fix clocks start at ``t_s``."""
        self.mode = "normal"
        self.cause = ""
        self.t_mode = t_s
        self.t_setpoint = t_s
        self.t_gps = t_s
        self.asym = [0.0] * 4
        self._since: dict[str, float] = {}
        self.ground_contact = False
        self.failed_rotor = None
        self.link_lost = self.gps_lost = self.battery_critical = False
        self.hold_point = None
        self.z_ref = None
        self.yaw = 0.0
        self.landing = False

    # ----- inputs between samples
    def setpoint_received(self, t_s: float) -> None:
        """A setpoint sampled at ``t_s`` arrived."""
        self.t_setpoint = t_s

    def gps_received(self, t_measured_s: float) -> None:
        """The estimator fused a fix measured at ``t_measured_s``."""
        self.t_gps = t_measured_s

    @property
    def disarmed(self) -> bool:
        """Motors off after a landing."""
        return self.mode == "landed"

    @property
    def attitude_only(self) -> bool:
        """No horizontal position loop: descending with attitude only, or a landing in ground contact (a
        vehicle on its feet cannot move sideways: a position loop would tip it over chasing an estimate)."""
        return self.mode == "descend" or self.ground_contact

    # ----- one position sample
    def update(self, t_s: float, pos, vel, throttle, thrust_n: float, v_batt_v: float, ref):
        """Detection and response at a position sample: returns the reference the position loop flies
        (``ref`` itself in normal flight); ``pos, vel`` the controller's state (world ENU), ``throttle`` the
        last four commands, ``thrust_n`` the last collective thrust command (N), ``v_batt_v`` the filtered
        pack voltage (V)."""
        if not self.enabled or self.mode == "landed":
            return ref
        if self.mode == "normal":
            self.yaw = float(ref.yaw_rad)
        self._detect_motor(t_s, throttle)
        self._detect_battery(t_s, v_batt_v)
        self._detect_link(t_s)
        self._detect_gps(t_s)
        return self._reference(t_s, pos, vel, thrust_n, ref)

    def _held(self, key: str, condition: bool, t_s: float):
        """Seconds ``condition`` has held without a break up to ``t_s`` (None when it does not hold now)."""
        if not condition:
            self._since.pop(key, None)
            return None
        return t_s - self._since.setdefault(key, t_s)

    def _record(self, t_s, name, stage, detail):
        self.timeline.record(t_s, f"failsafe.{name}", stage, detail)

    def _detect_motor(self, t_s, u) -> None:
        if self.failed_rotor is not None or self.p["motor.action"] == "none" or self.ground_contact:
            return      # on the ground the feet, not the rotors, hold the attitude: commands differ freely
        a = self._a_motor
        s = u[0] + u[1] + u[2] + u[3]
        worst, i_w = -1.0, 0
        for i in range(4):
            d = u[i] - (s - u[i]) / 3.0
            self.asym[i] += a * (d - self.asym[i])
            if self.asym[i] > worst:
                worst, i_w = self.asym[i], i
        held = self._held("motor", worst > self.p["motor.threshold"], t_s)
        if held is not None and held >= self.p["motor.persist_s"] - 1e-9:
            self.failed_rotor = i_w
            self._record(t_s, "motor", "detected", f"rotor {i_w}: command {worst:+.3f} above the others for "
                         f"{held:.2f} s")
            self._engage(t_s, "land" if self.p["motor.action"] == "land" else "hold", "motor")

    def _detect_battery(self, t_s, v) -> None:
        if self.battery_critical:
            return
        limit = self.p["battery.critical_cell_v"] * self.cells
        held = self._held("battery", v < limit, t_s)
        if held is not None and held >= self.p["battery.persist_s"] - 1e-9:
            self.battery_critical = True
            self._record(t_s, "battery", "detected", f"pack {v:.2f} V < {limit:.2f} V "
                         f"({self.p['battery.critical_cell_v']:g} V x {self.cells} cells)")
            self._engage(t_s, "land", "battery")

    def _detect_link(self, t_s) -> None:
        age = t_s - self.t_setpoint
        if not self.link_lost and age > self.p["link.timeout_s"] + 1e-9:
            self.link_lost = True
            self._record(t_s, "link", "detected", f"no setpoint for {age:.3f} s")
            self._engage(t_s, "hold", "link")
        elif self.link_lost and age <= self.p["link.timeout_s"] + 1e-9:
            self.link_lost = False
            if self.mode == "hold" and self.cause == "link":
                self._record(t_s, "link", "recovered", "setpoints back: resuming the reference")
                self._set_mode(t_s, "normal", "")
        if self.link_lost and self.mode == "hold" and self.cause == "link" and \
                t_s - self.t_mode >= self.p["link.hold_s"] - 1e-9:
            self._engage(t_s, "land", "link")

    def _detect_gps(self, t_s) -> None:
        age = t_s - self.t_gps
        timeout = self.p["gps.timeout_s"]
        if not self.gps_lost and age > timeout + 1e-9:
            self.gps_lost = True
            self._record(t_s, "gps", "detected", f"no fix measured for {age:.2f} s")
            act = self.p["gps.action"]
            if act != "none":
                self._engage(t_s, "descend" if act == "descend" else "hold", "gps")
        elif self.gps_lost and age <= timeout + 1e-9:
            self.gps_lost = False
            self._record(t_s, "gps", "recovered", "fixes back")
            if self.mode in ("hold", "descend") and self.cause == "gps":
                if self.landing:
                    self._record(t_s, "gps", "failsafe", f"land at {self.p['land.rate_m_s']:g} m/s")
                self._set_mode(t_s, "land" if self.landing else "normal", "gps")
        if self.gps_lost and self.mode == "land" and self.p["gps.action"] != "none":
            self._engage(t_s, "descend", "gps")     # no position to land on: attitude only

    def _engage(self, t_s, mode, cause) -> None:
        rank = {"normal": 0, "hold": 1, "land": 2, "descend": 2, "landed": 3}
        if not (rank[mode] > rank[self.mode] or (mode == "descend" and self.mode == "land")):
            return
        if mode == "land":
            self.landing = True
        details = {"hold": "position hold at the present point",
                   "land": f"land at {self.p['land.rate_m_s']:g} m/s",
                   "descend": f"descend with attitude only at {self.p['descend.rate_m_s']:g} m/s"}
        self._record(t_s, cause, "failsafe", details[mode])
        self._set_mode(t_s, mode, cause)

    def _set_mode(self, t_s, mode, cause) -> None:
        self.mode, self.cause, self.t_mode = mode, cause, t_s
        self.hold_point = None       # taken at the next reference
        self._since.pop("landed", None)

    def _reference(self, t_s, pos, vel, thrust_n, ref):
        from flightwind_ros.quad.controller import Reference

        mode = self.mode
        if mode == "normal":
            return ref
        if self.hold_point is None:
            self.hold_point = (float(pos[0]), float(pos[1]), float(pos[2]))
            self.z_ref = self.hold_point[2]
        hx, hy, hz = self.hold_point
        if mode == "hold":
            return Reference((hx, hy, hz), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), self.yaw)
        rate = self.p["land.rate_m_s"] if mode == "land" else self.p["descend.rate_m_s"]
        margin = self.p["land.ground_margin_m"]
        # lower the set-point at the rate, but never more than the margin + 1 m under the estimate (no windup
        # against the ground)
        self.z_ref = max(self.z_ref - rate * self.dt_s, float(pos[2]) - margin - 1.0)
        vz = -rate if self.z_ref > float(pos[2]) - margin - 1.0 + 1e-9 else 0.0
        still = abs(float(vel[2])) < self.p["land.still_m_s"] and self.z_ref < float(pos[2]) - margin
        contact = still or self.ground_contact      # latched: a bounce does not give the position loop back
        if contact and not self.ground_contact:
            self._record(t_s, "ground", "note", f"ground contact at z {float(pos[2]):.2f} m: horizontal loop off")
        self.ground_contact = contact
        held = self._held("landed", still and thrust_n < self.p["land.thrust_fraction"] * self.weight_n, t_s)
        if held is not None and held >= self.p["land.detect_s"] - 1e-9:
            self._record(t_s, "land", "note", f"touchdown at z {float(pos[2]):.2f} m: motors off")
            self.mode = "landed"
            return ref
        if mode == "descend" or contact:
            return Reference((float(pos[0]), float(pos[1]), self.z_ref), (float(vel[0]), float(vel[1]), vz),
                             (0.0, 0.0, 0.0), self.yaw)
        return Reference((hx, hy, self.z_ref), (0.0, 0.0, vz), (0.0, 0.0, 0.0), self.yaw)
