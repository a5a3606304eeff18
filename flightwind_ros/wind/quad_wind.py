"""The quadrotor scenario's wind model from its ``wind`` section (``none | constant | step | dryden``).

One factory for the batch runner (:class:`flightwind_ros.quad.sim.QuadSim`) and the ``wind_field`` node, so
both draw the same wind from the same seed. It lives in the wind package, not beside the batch runner, so
that the node imports only the wind model it builds (the Dryden model, with scipy, only when it is chosen).
"""
from __future__ import annotations

from typing import Mapping


def make_quad_wind(p: Mapping, seed: int):
    """Wind model (common ``velocity(t, position)`` interface, world ENU, m/s) from the quadrotor scenario's
    validated wind section ``p`` (``flightwind_ros.quad.scenario.WIND_SCHEMA``), or None for ``model: none``.
    ``seed`` seeds the Dryden turbulence."""
    model = p["model"]
    if model == "none":
        return None
    if model == "constant":
        from flightwind_ros.wind.steady import ConstantWind

        return ConstantWind(p["velocity_m_s"])
    if model == "step":
        from flightwind_ros.wind.steady import StepWind

        return StepWind(p["velocity_m_s"], p["step_time_s"], p["before_m_s"], p["rise_s"])
    from flightwind_ros.wind.dryden import DrydenWind

    return DrydenWind(p["velocity_m_s"], p["w20_m_s"], p["sample_dt_s"], seed, span_m=p["angular_span_m"])
