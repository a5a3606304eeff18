"""Figures for the report: matplotlib (Agg), PNG, labelled axes with units, legends, grid.

Every function returns a ``matplotlib.figure.Figure``; :func:`save` writes it as PNG and
closes it. Figures are sized for an A4 thesis page (16 cm wide at 150 dpi).
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

WIDTH_IN = 6.3
DPI = 150
plt.rcParams.update({"axes.grid": True, "grid.alpha": 0.35, "font.size": 9, "legend.fontsize": 8,
                     "axes.titlesize": 10, "figure.dpi": DPI, "savefig.dpi": DPI,
                     "axes.formatter.useoffset": False})


def figure(nrows: int = 1, ncols: int = 1, height_in: float | None = None, sharex: bool = True):
    """A figure with ``nrows x ncols`` axes (always a flat list of axes)."""
    h = height_in or (1.9 * nrows + 0.6)
    fig, axes = plt.subplots(nrows, ncols, figsize=(WIDTH_IN, h), sharex=sharex, squeeze=False,
                             layout="constrained")
    return fig, list(axes.ravel())


def save(fig, path: str | Path) -> Path:
    """Write ``fig`` as PNG and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    plt.close(fig)
    return path


def time_panels(title: str, t_s, panels: Sequence[dict], xlabel: str = "time [s]"):
    """Stacked time plots. ``panels``: ``{'ylabel', 'lines': [(y, label, style-kwargs), ...], 'hlines': [...],
    'legend': bool, 'legend_ncols': int}``.

    ``t_s`` is a single array or, per line, a tuple ``(t, y)`` in place of ``y``.
    """
    fig, axes = figure(len(panels))
    for ax, p in zip(axes, panels):
        for line in p["lines"]:
            y, label = line[0], line[1]
            kw = line[2] if len(line) > 2 else {}
            if isinstance(y, tuple):
                ax.plot(y[0], y[1], label=label, **kw)
            else:
                ax.plot(t_s, y, label=label, **kw)
        for h in p.get("hlines", []):
            ax.axhline(h[0], color=h[2] if len(h) > 2 else "k", ls="--", lw=0.8, label=h[1])
        ax.set_ylabel(p["ylabel"])
        if p.get("legend", True):
            ax.legend(loc="best", ncols=p.get("legend_ncols", min(4, max(1, len(p["lines"])))))
    axes[-1].set_xlabel(xlabel)
    axes[0].set_title(title)
    return fig


def overlay_panels(title: str, runs: Sequence[tuple[str, np.ndarray, dict]], panels: Sequence[tuple[str, str]]):
    """Comparison plot: for each ``(column, ylabel)`` in ``panels`` one axis with every run's ``data[column]``.

    ``runs`` are ``(label, t_s, data)``.
    """
    fig, axes = figure(len(panels))
    for ax, (col, ylabel) in zip(axes, panels):
        for label, t, data in runs:
            if col in data:
                ax.plot(t, data[col], label=label, lw=1.0)
        ax.set_ylabel(ylabel)
        ax.legend(loc="best")
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title(title)
    return fig


def psd_plot(title: str, spectra: Sequence[tuple[str, np.ndarray, np.ndarray, str]], peaks=None):
    """Log-log PSD plot; ``spectra`` = ``(label, f, psd, unit)``; one axis per distinct unit."""
    units = list(dict.fromkeys(s[3] for s in spectra))
    fig, axes = figure(len(units), sharex=True)
    for ax, unit in zip(axes, units):
        for label, f, p, u in spectra:
            if u != unit:
                continue
            m = f > 0
            ax.loglog(f[m], p[m], label=label, lw=1.0)
        u = f"({unit})" if "/" in unit or "·" in unit else unit
        ax.set_ylabel(f"PSD [{u}²/Hz]")
        ax.legend(loc="best")
    if peaks:
        for ax, unit in zip(axes, units):
            for label, fp, u in peaks:
                if u == unit and np.isfinite(fp):
                    ax.axvline(fp, color="0.4", ls=":", lw=0.8)
    axes[-1].set_xlabel("frequency [Hz]")
    axes[0].set_title(title)
    return fig


def rainflow_plot(title: str, cycles: dict[str, np.ndarray], unit_scale: dict[str, tuple[float, str]]):
    """Histogram of rainflow ranges (cycle counts) per load; ``cycles[name]`` = (K,3) (range, mean, count)."""
    fig, axes = figure(len(cycles), sharex=False)
    for ax, (name, cyc) in zip(axes, cycles.items()):
        scale, unit = unit_scale.get(name, (1.0, ""))
        if cyc.size:
            ax.hist(cyc[:, 0] / scale, bins=40, weights=cyc[:, 2], color="C0", alpha=0.8,
                    label=f"{cyc[:, 2].sum():.1f} cycles")
            ax.set_yscale("log")
            ax.legend(loc="best")
        ax.set_xlabel(f"{name} range [{unit}]")
        ax.set_ylabel("cycles [-]")
    axes[0].set_title(title)
    return fig


def power_curve_plot(v_bins, p_bins, v_samples, p_samples, weibull=None, title="Power curve"):
    """Binned power curve over the samples, with the fitted Weibull pdf on a twin axis."""
    fig, (ax,) = figure(1, height_in=3.2)
    ax.plot(v_samples, np.asarray(p_samples) / 1e6, ".", ms=1.5, color="0.7", label="samples")
    ax.plot(v_bins, np.asarray(p_bins) / 1e6, "o-", color="C0", label="IEC bins (0.5 m/s)")
    ax.set_xlabel("hub-height wind speed [m/s]")
    ax.set_ylabel("power [MW]")
    ax.set_ylim(bottom=0)
    if weibull is not None:
        from scipy import stats

        k, c = weibull
        ax2 = ax.twinx()
        v = np.linspace(0.01, max(25.0, float(np.nanmax(v_samples))), 300)
        ax2.plot(v, stats.weibull_min.pdf(v, k, scale=c), "C1--", label=f"Weibull k={k:.2f}, c={c:.2f} m/s")
        ax2.hist(v_samples, bins=40, density=True, color="C1", alpha=0.15)
        ax2.set_ylabel("probability density [1/(m/s)]")
        ax2.grid(False)
        ax2.set_ylim(bottom=0)
        ax.set_zorder(ax2.get_zorder() + 1)  # the power curve above the wind histogram
        ax.patch.set_visible(False)
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = ax2.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, loc="center left")
    else:
        ax.legend(loc="center left")
    ax.set_title(title)
    return fig


def harmonics_plot(orders, amplitudes, f1_hz, thd, label="current"):
    """Bar chart of harmonic amplitudes in % of the fundamental."""
    fig, (ax,) = figure(1, height_in=2.8)
    a = np.asarray(amplitudes)
    ax.bar(orders[1:], 100 * a[1:] / a[0], color="C3", label=f"{label}: THD = {100 * thd:.2f} %")
    ax.set_xlabel(f"harmonic order [-] (fundamental {f1_hz:g} Hz)")
    ax.set_ylabel("amplitude [% of fundamental]")
    ax.legend(loc="best")
    ax.set_title("Harmonic spectrum")
    return fig


def timing_plot(timing: dict):
    """Achieved rate and p99 stamp jitter per topic (horizontal bars)."""
    topics = [t for t, v in timing.items() if np.isfinite(v.get("rate_hz", np.nan))]
    fig, axes = figure(1, 2, height_in=0.25 * len(topics) + 1.2, sharex=False)
    y = np.arange(len(topics))
    axes[0].barh(y, [timing[t]["rate_hz"] for t in topics], color="C0")
    axes[0].set_yticks(y, topics)
    axes[0].set_xlabel("achieved rate [Hz]")
    axes[0].invert_yaxis()
    axes[1].barh(y, [1e3 * timing[t]["jitter_p99_s"] for t in topics], color="C2")
    axes[1].set_yticks(y, [""] * len(topics))
    axes[1].set_xlabel("stamp jitter p99 [ms]")
    axes[1].invert_yaxis()
    axes[0].set_title("Topic rates and jitter")
    return fig
