"""``report.html``: the whole comparison in one self-contained, interactive page.

The page works from ``file://`` with no network: its data (every table of ``tables/``,
the plan and manifest, the per-trial series, the static PNG figures) are JSON in the
page, its charts are plotly.js, inlined once from the ``plotly`` wheel
(:func:`plotly.offline.get_plotlyjs`), and its own script and style sit beside this
module (``assets/``). A Content-Security-Policy forbids every request. See
docs/runner.md, "The report page".
"""

from __future__ import annotations

from .page import write_html
from .series import trial_series

__all__ = ["trial_series", "write_html"]
