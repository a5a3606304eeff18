"""LiPo battery pack: OCV(SoC) table, internal resistance, coulomb counting (reference model).

v_term = n_cells · OCV_cell(SoC) − R_int · I,    dSoC/dt = −I / (3600 · C_Ah)

With the ESCs drawing I = Σ uᵢ iᵢ + I_aux and iᵢ = (uᵢ v_term − Ke ωᵢ)/R_m the terminal voltage
has the closed form v = (OCV + R_int (b − I_aux)) / (1 + R_int a), a = Σuᵢ²/R_m, b = Σ uᵢ Ke ωᵢ / R_m,
so sag under load lowers every motor's voltage and performance fades as the pack drains.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from flightwind_ros.quad.vehicle import Vehicle


class Battery:
    """Pack model of vehicle ``veh`` (stateless helpers; the plant integrates SoC)."""

    def __init__(self, veh: Vehicle):
        P = veh.params
        self.veh = veh
        self.cells = int(P["battery.cells"])
        self.capacity_ah = float(P["battery.capacity_ah"])
        self.resistance_ohm = float(P["battery.resistance_ohm"])
        self.aux_current_a = float(P["battery.avionics_current_a"])
        self._grid = np.asarray(P["battery.soc_grid"], float)
        self._ocv = np.asarray(P["battery.cell_ocv_v"], float)

    def ocv_v(self, soc: float) -> float:
        """Open-circuit pack voltage (V)."""
        return self.cells * float(np.interp(soc, self._grid, self._ocv))

    def terminal_voltage_v(self, soc: float, current_a: float) -> float:
        """Terminal voltage (V) while delivering ``current_a``."""
        return self.ocv_v(soc) - self.resistance_ohm * current_a

    def loaded_voltage_v(self, soc: float, throttle: Sequence[float], omega_rad_s: Sequence[float]) -> float:
        """Terminal voltage with four ESCs at ``throttle`` driving motors at ``omega_rad_s`` (closed form)."""
        v = self.veh
        u = np.asarray(throttle, float)
        w = np.asarray(omega_rad_s, float)
        a = float(u @ u) / v.resistance_ohm
        b = v.ke_v_s_rad * float(u @ w) / v.resistance_ohm
        rb = self.resistance_ohm
        return (self.ocv_v(soc) + rb * (b - self.aux_current_a)) / (1.0 + rb * a)

    def soc_rate_per_s(self, current_a: float) -> float:
        """dSoC/dt (1/s)."""
        return -current_a / (3600.0 * self.capacity_ah)

    def energy_wh(self, soc_from: float = 1.0, soc_to: float = 0.0, n: int = 2001) -> float:
        """Open-circuit energy between two states of charge (Wh): C ∫ OCV dSoC."""
        s = np.linspace(soc_to, soc_from, n)
        return self.capacity_ah * float(np.trapezoid([self.ocv_v(x) for x in s], s))
