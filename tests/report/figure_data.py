"""Synthetic data the figure tests draw: a 0.8 Hz swing per method, and a small figure.

Imported by the report's figure tests (pytest puts this folder on ``sys.path``: the tests
are not a package).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from segpose.report import figures as F
from segpose.report.styles import PALETTE


def swing_series(n_methods: int) -> tuple[dict, dict]:
    """Each method's stored series and apex table: a 20° swing at 0.8 Hz, noisier by method."""
    t = np.arange(0, 6, 1 / 120)
    truth = 20 * np.sin(2 * np.pi * 0.8 * t)
    series, apexes = {}, {}
    rng = np.random.default_rng(0)
    for i in range(n_methods):
        est = truth + rng.normal(0, 0.3 * (i + 1), t.size)
        series[f"p{i}/e"] = pd.DataFrame(
            {
                "time_s": t,
                "true_deg": truth,
                "est_deg": est,
                "orientation_err_deg": np.abs(est - truth),
                "position_err_mm": 1.0,
            }
        )
        k = np.arange(8)
        apexes[f"p{i}/e"] = pd.DataFrame(
            {
                "kind": np.where(k % 2, "min", "max"),
                "k": k // 2,
                "theta_true_deg": 20.0,
                "theta_est_deg": 20.0 + rng.normal(0, 0.2, 8),
                "e_pct": rng.normal(0, 1, 8),
                "f_true_hz": 0.8,
                "f_est_hz": 0.8 + rng.normal(0, 0.01, 8),
            }
        )
    return series, apexes


def panels_figure(title: str = "panel", key: bool = False) -> plt.Figure:
    """A 2 × 2 constrained grid of sines (``figures._grid``), with the methods' key if asked."""
    fig, axes = F._grid(2, 2, 1.2, sharex=True)
    t = np.linspace(0, 3, 400)
    for i, ax in enumerate(axes.flat):
        ax.plot(t, np.sin((i + 1) * t), color=PALETTE[i])
        ax.set_title(f"{title} {i}")
    if key:
        for ax in axes[:, 0]:
            ax.set_ylabel("angle (deg)")
        F._key(fig, F.method_styles(["a/x", "b/x"]))
    return fig
