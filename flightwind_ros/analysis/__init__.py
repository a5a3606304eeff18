"""Bag analysis: metrics, fatigue and spectra, plots and a self-contained HTML report.

``analyze_bag(bag_path, out_dir) -> dict`` is the entry point (imported lazily, so that importing
``flightwind_ros.analysis.quad_metrics`` from a batch runner does not pull in matplotlib).
"""


def __getattr__(name):
    if name in ("analyze_bag", "compare_bags", "export_bag"):
        from . import analyze

        return getattr(analyze, name)
    raise AttributeError(name)
