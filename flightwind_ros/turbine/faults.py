"""The turbine's fault catalogue: electrical (grid, generator, converter) and mechanical/control kinds.

``TURBINE_FAULTS`` validates a turbine scenario's ``faults:`` list (``flightwind faults list`` prints it). The
electrical kinds are applied by :class:`~flightwind_ros.turbine.grid_interface.GridInterface`
(:mod:`flightwind_ros.turbine.electrical_faults`); the mechanical and control kinds by the plant and the
controller (:mod:`flightwind_ros.turbine.mechanical_faults`), and the supervisor
(:mod:`flightwind_ros.turbine.supervisor`) decides the response.
"""
from __future__ import annotations

from flightwind_ros.core.faults import FaultCatalogue
from flightwind_ros.turbine.electrical_faults import ELECTRICAL_FAULT_KINDS
from flightwind_ros.turbine.mechanical_faults import MECHANICAL_FAULT_KINDS

TURBINE_FAULTS = FaultCatalogue("turbine", list(ELECTRICAL_FAULT_KINDS) + list(MECHANICAL_FAULT_KINDS))
