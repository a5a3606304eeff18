"""The turbine's electrical fault kinds: grid, generator and converter (``applies_in`` ``grid``).

:mod:`flightwind_ros.turbine.faults` joins :data:`ELECTRICAL_FAULT_KINDS` with the mechanical and control
kinds into the turbine catalogue; :class:`flightwind_ros.turbine.grid_interface.GridInterface` applies them
(``set_faults``). Voltages are per unit of the DFIG's rated voltage, impedances per unit on the DFIG base
(``dfig.base_power_va``, ``dfig.rated_voltage_v``). Unbalanced dips follow Bollen's ABC classification
(M. H. J. Bollen, *Understanding Power Quality Problems*, IEEE Press 2000, ch. 4): the retained voltage is
the characteristic voltage ``V`` of the dip type, the named phase (or phase pair) is the faulted one.
The zero sequence never reaches the machine (three-wire stator and converter), so only the positive and
negative sequences are applied (:mod:`flightwind_ros.turbine.symmetrical_components`).
"""
from __future__ import annotations

from flightwind_ros.core.faults import FaultKind
from flightwind_ros.core.params import Param

SYSTEM = "turbine"
APPLIES_IN = "grid"

#: the kinds that change the grid source seen behind the grid impedance
SOURCE_KINDS = ("three_phase_dip", "single_phase_ground_dip", "phase_phase_dip", "frequency_step",
                "frequency_ramp", "phase_jump", "islanding")
#: the kinds that act at the stator terminals or inside the converter
MACHINE_KINDS = ("stator_short_circuit", "igbt_short", "igbt_open", "dc_capacitor_degradation",
                 "converter_trip")

_PHASE = Param("phase", "a", "faulted phase", choices=("a", "b", "c"))
_LEG = Param("leg", "a", "rotor-side converter bridge leg (rotor phase) of the device", choices=("a", "b", "c"))
_DEVICE = Param("device", "upper", "which IGBT of the leg: upper (to the + rail) or lower (to the - rail)",
                choices=("upper", "lower"))

ELECTRICAL_FAULT_KINDS: list[FaultKind] = [
    FaultKind(
        "three_phase_dip", SYSTEM, "balanced three-phase voltage dip of the grid source (Bollen type A)",
        APPLIES_IN,
        (Param("retained_pu", 0.2, "retained source voltage (all three phases), pu of the pre-fault voltage", "pu",
               min=0.0, max=1.2),
         Param("recovery_s", 0.0, "linear recovery ramp back to the pre-fault voltage after duration_s "
               "(0 = step)", "s", min=0.0, max=60.0)),
        "crowbar on rotor over-current, DC chopper on DC over-voltage; under-voltage relay trips when the "
        "voltage stays below the grid-code curve"),
    FaultKind(
        "single_phase_ground_dip", SYSTEM,
        "single-phase-to-ground fault (Bollen type B, zero sequence blocked): positive sequence (2+V)/3, "
        "negative sequence (1-V)/3 of the pre-fault voltage", APPLIES_IN,
        (_PHASE,
         Param("retained_pu", 0.0, "retained voltage V of the faulted phase", "pu", min=0.0, max=1.0)),
        "the negative sequence gives a 2x grid-frequency torque ripple; crowbar / chopper on thresholds"),
    FaultKind(
        "phase_phase_dip", SYSTEM,
        "phase-to-phase fault (Bollen type C): positive sequence (1+V)/2, negative sequence (1-V)/2",
        APPLIES_IN,
        (Param("phases", "bc", "faulted phase pair", choices=("bc", "ca", "ab")),
         Param("retained_pu", 0.0, "characteristic retained voltage V (0 = bolted fault)", "pu",
               min=0.0, max=1.0)),
        "the negative sequence gives a 2x grid-frequency torque ripple; crowbar / chopper on thresholds"),
    FaultKind(
        "stator_short_circuit", SYSTEM,
        "three-phase short circuit at the stator terminals through impedance_pu (the turbine seed's case: "
        "5.2 s for 0.1 s)", APPLIES_IN,
        (Param("impedance_pu", 0.01, "fault impedance magnitude at the stator terminals", "pu",
               min=0.0, max=10.0),
         Param("x_over_r", 1.0, "X/R ratio of the fault impedance", "", min=0.0, max=100.0)),
        "the crowbar fires on the rotor over-current; the stator differential relay opens the breaker after "
        "its delay (protection.differential_delay_s, 23 ms)"),
    FaultKind(
        "frequency_step", SYSTEM, "grid frequency steps by delta_hz (the source phasor then rotates in the "
        "nominal dq frame)", APPLIES_IN,
        (Param("delta_hz", -0.5, "frequency deviation", "Hz", min=-10.0, max=10.0),),
        "under/over-frequency relay trips when outside its band for its delay"),
    FaultKind(
        "frequency_ramp", SYSTEM, "grid frequency ramps at rocof_hz_per_s until delta_hz is reached",
        APPLIES_IN,
        (Param("delta_hz", -1.0, "final frequency deviation", "Hz", min=-10.0, max=10.0),
         Param("rocof_hz_per_s", 0.5, "rate of change of frequency", "Hz/s", min=0.0, max=20.0,
               min_exclusive=True)),
        "under/over-frequency relay trips when outside its band for its delay"),
    FaultKind(
        "phase_jump", SYSTEM, "the source phasor jumps by angle_deg (and jumps back when the fault clears)",
        APPLIES_IN,
        (Param("angle_deg", 30.0, "phase jump", "deg", min=-180.0, max=180.0),),
        "the stator flux transient drives the rotor current; crowbar on rotor over-current"),
    FaultKind(
        "islanding", SYSTEM, "loss of grid: the source disconnects, the terminals feed only a local "
        "resistive load", APPLIES_IN,
        (Param("local_load_pu", 0.5, "local resistive load left on the terminals at rated voltage", "pu",
               min=0.01, max=5.0),),
        "under/over-voltage or frequency relay trips the turbine"),
    FaultKind(
        "igbt_short", SYSTEM, "one IGBT of the rotor-side converter shorted: its leg's output is clamped "
        "to that device's DC rail (averaged model: the bridge leg's effect)", APPLIES_IN,
        (_LEG, _DEVICE),
        "DC offset in the rotor current; the crowbar (rotor over-current) and the converter over-current "
        "trip act on their thresholds"),
    FaultKind(
        "igbt_open", SYSTEM, "one IGBT of the rotor-side converter stuck open: its leg cannot drive that "
        "device's polarity while the phase current needs it (the antiparallel diode of the other device "
        "conducts)", APPLIES_IN,
        (_LEG, _DEVICE),
        "DC offset and half-wave distortion in the rotor current; converter over-current trip on limit"),
    FaultKind(
        "dc_capacitor_degradation", SYSTEM, "DC-link capacitance multiplied by capacitance_factor (aged "
        "electrolytic capacitors)", APPLIES_IN,
        (Param("capacitance_factor", 0.5, "remaining fraction of the DC-link capacitance", "",
               min=0.02, max=1.0),),
        "DC-link ripple and transients grow by 1/factor; DC chopper on DC over-voltage"),
    FaultKind(
        "converter_trip", SYSTEM, "converter gates blocked: the rotor-side converter stops regulating and the "
        "rotor current flows in the crowbar (the machine runs as an induction generator with R_r + R_cb, "
        "drawing its magnetising current from the grid); a blocked grid-side converter stops feeding the DC "
        "link", APPLIES_IN,
        (Param("converters", "both", "which converter's gates are blocked", choices=("rsc", "gsc", "both")),),
        "crowbar conducts the rotor current; with the GSC blocked the rotor power charges the DC link up to the "
        "chopper"),
]

#: name -> kind, for the model
ELECTRICAL_KINDS_BY_NAME = {k.name: k for k in ELECTRICAL_FAULT_KINDS}
