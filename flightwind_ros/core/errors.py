"""Errors raised by models and runners (configuration errors live in :mod:`.params`)."""


class SimulationError(RuntimeError):
    """A run stopped: its state diverged, or an input (reference, wind file) is infeasible.

    The message names the quantity, its value and the simulated time.
    """
