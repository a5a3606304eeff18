"""Analytic (quasi-static) hover endurance of a vehicle: the reference figure of ``flightwind quad endurance``
and of the batch runner's hover-to-reserve runs (:meth:`flightwind_ros.quad.sim.QuadSim.endurance_figures`).

A model, not a CLI helper: it lives beside the vehicle so that the batch simulator does not import a CLI module.
"""
from __future__ import annotations

import numpy as np

from flightwind_ros.quad.vehicle import Vehicle


def endurance_analytic(v: Vehicle) -> dict:
    """Quasi-static hover endurance: ∫ dSoC / I_hover(SoC) from full to reserve (or to infeasible hover).

    Steady hover trim out of ground effect with battery sag at every state of charge, in steps of 0.2 % SoC.
    Returns minutes, the SoC where it stopped, why, and the electrical energy used (Wh)."""
    soc, t, dsoc = v.params["battery.initial_soc"], 0.0, 0.002
    reserve = v.params["battery.reserve_soc"]
    reason = "reserve_soc reached"
    energy = 0.0
    while soc > reserve:
        tr = v.hover_trim(soc=soc - 0.5 * dsoc)
        if np.max(tr["throttle"]) > 1.0:
            reason = "hover throttle exceeds 1 (voltage sag)"
            break
        dt = dsoc * 3600 * v.params["battery.capacity_ah"] / tr["battery_current_a"]
        t += dt
        energy += tr["electrical_power_w"] * dt
        soc -= dsoc
    return {"minutes": t / 60, "end_soc": soc, "stop": reason, "energy_wh": energy / 3600}
