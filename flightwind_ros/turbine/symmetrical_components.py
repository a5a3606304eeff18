"""Symmetrical components (Fortescue) of three-phase phasors, the phase voltages of the standard dip types,
and their image in the simulation's dq frame.

Phasors are complex RMS values in pu, phase ``a`` as the reference; ``a = exp(j 2 pi / 3)``. Fortescue::

    [V0, V1, V2] = 1/3 [[1, 1, 1], [1, a, a^2], [1, a^2, a]] [Va, Vb, Vc]

Dip types (M. H. J. Bollen, *Understanding Power Quality Problems*, IEEE Press 2000, sec. 4.4; ``V`` the
characteristic retained voltage, pre-fault voltage 1, the faulted phase ``a`` or pair ``bc``):

* A, three-phase:          Va = V,  Vb = a^2 V,              Vc = a V
* B, single phase to ground: Va = V, Vb = a^2,               Vc = a
* C, phase to phase:       Va = 1,  Vb = -1/2 - j sqrt3/2 V, Vc = -1/2 + j sqrt3/2 V

so type B has V1 = (2 + V)/3, V2 = V0 = (V - 1)/3 and type C V1 = (1 + V)/2, V2 = (1 - V)/2, V0 = 0.
Another faulted phase rotates the set: the sequences of a dip on phase ``b`` are those on ``a`` with
``V1`` unchanged and ``V2`` multiplied by ``a`` (``V0`` by ``a^2``).

dq image. The space vector (amplitude invariant, pu) of a set with sequences V1, V2 is
``V1 e^{j w t} + conj(V2) e^{-j w t}`` (the zero sequence has none); in the frame rotating at ``+w``
(d axis on phase a at t = 0) it is ``V1 + conj(V2) e^{-j 2 w t}``: the negative sequence rotates at
``-2 w``, the 100 Hz ripple a DFIG sees in an unbalanced dip.
"""
from __future__ import annotations

import cmath
import math

import numpy as np

A = cmath.exp(2j * math.pi / 3)
#: Fortescue matrix: sequences (0, 1, 2) = FORTESCUE @ phases (a, b, c)
FORTESCUE = np.array([[1, 1, 1], [1, A, A * A], [1, A * A, A]], complex) / 3.0
#: inverse: phases = INVERSE_FORTESCUE @ sequences
INVERSE_FORTESCUE = np.array([[1, 1, 1], [1, A * A, A], [1, A, A * A]], complex)

_PHASE_INDEX = {"a": 0, "b": 1, "c": 2}
_PAIR_OPPOSITE = {"bc": "a", "ca": "b", "ab": "c"}


def sequences(phases) -> np.ndarray:
    """(V0, V1, V2) of the phasors (Va, Vb, Vc)."""
    return FORTESCUE @ np.asarray(phases, complex)


def phases(seq) -> np.ndarray:
    """(Va, Vb, Vc) of the sequences (V0, V1, V2)."""
    return INVERSE_FORTESCUE @ np.asarray(seq, complex)


def _rotate_to(phase: str, va_vb_vc) -> np.ndarray:
    """A dip computed with phase ``a`` as its symmetry axis, moved to ``phase``."""
    k = _PHASE_INDEX[phase]
    v = np.asarray(va_vb_vc, complex)
    # the symmetry phase moves from a to the k-th phase; each phasor keeps its own phase's angle
    out = np.empty(3, complex)
    for i in range(3):
        out[(i + k) % 3] = v[i] * A ** (-k)
    return out


def dip_phases(kind: str, retained_pu: float, phase: str = "a") -> np.ndarray:
    """Phase voltages (pu of the pre-fault voltage) of a dip of Bollen ``kind`` ``"A"``, ``"B"`` or ``"C"``.

    ``phase``: for B the faulted phase, for C the phase *not* involved (``a`` for a b-c fault).
    """
    v = float(retained_pu)
    if kind == "A":
        base = [v, A * A * v, A * v]
    elif kind == "B":
        base = [v, A * A, A]
    elif kind == "C":
        base = [1.0, -0.5 - 0.5j * math.sqrt(3) * v, -0.5 + 0.5j * math.sqrt(3) * v]
    else:
        raise ValueError(f"dip type {kind!r}: one of A, B, C")
    return _rotate_to(phase, base)


def fault_sequences(kind: str, retained_pu: float, which: str = "a") -> tuple[complex, complex]:
    """(V1, V2) in pu of the pre-fault voltage for a fault kind of the catalogue (zero sequence dropped).

    ``kind``: ``three_phase_dip``, ``single_phase_ground_dip`` (``which`` the faulted phase) or
    ``phase_phase_dip`` (``which`` the faulted pair ``bc``/``ca``/``ab``).
    """
    if kind == "three_phase_dip":
        seq = sequences(dip_phases("A", retained_pu))
    elif kind == "single_phase_ground_dip":
        seq = sequences(dip_phases("B", retained_pu, which))
    elif kind == "phase_phase_dip":
        seq = sequences(dip_phases("C", retained_pu, _PAIR_OPPOSITE[which]))
    else:
        raise ValueError(f"not an unbalanced-dip kind: {kind!r}")
    return complex(seq[1]), complex(seq[2])


def dq_phasor(v1: complex, v2: complex, omega_rad_s: float, t_s: float) -> complex:
    """Space vector in the frame rotating at ``+omega`` (d on phase a at t = 0): ``V1 + conj(V2) e^{-j2wt}``."""
    return v1 + v2.conjugate() * cmath.exp(-2j * omega_rad_s * t_s)


def phase_voltages_from_dq(v_dq: complex, omega_rad_s: float, t_s: float) -> np.ndarray:
    """Instantaneous phase voltages (pu peak = pu RMS scale of the space vector) from a dq value."""
    sv = v_dq * cmath.exp(1j * omega_rad_s * t_s)
    return np.array([(sv * A ** (-k)).real for k in range(3)])
