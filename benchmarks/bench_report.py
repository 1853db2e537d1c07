"""The report is no slower than the computation it reports (issue 20, item 5).

Run with ``.venv/bin/pytest benchmarks/bench_report.py --benchmark-only -s -p no:cacheprovider``
(``make demo``'s matrix: senesh2009, 720 cells; about 4 minutes on the 2-core machine, more
when it is shared). ``SEGPOSE_BENCH_REPORT=demo`` runs the 48-cell demo instead.

One run computes the cells (``manifest.json`` ``timings.wall_seconds``: loading, planning,
computing) and then the whole report, ``report.md`` with its tables, the static figures and
``report.html``, which :func:`segpose.report.build_report` times itself
(``timings.report_seconds``). Both are measured in the same run, one after the other, so the
ratio is meaningful on the shared machine. Asserted: ``report_seconds / wall_seconds ≤ 1``.
Between the two, the run computes the statistics of the comparisons (``tables_seconds``:
F-tests, t-tests, mixed models, ``build_tables``); they are in neither time and printed
beside them.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from segpose.plan import load_experiment
from segpose.runner import run_experiment


def test_report_takes_at_most_the_cells_time(benchmark, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    name = os.environ.get("SEGPOSE_BENCH_REPORT", "senesh2009")
    root = Path(__file__).resolve().parents[1] / "experiments"
    experiment = load_experiment(root / f"{name}.toml", max_cells=None)
    out = tmp_path / name

    def run() -> dict[str, float]:
        run_experiment(experiment, out, workers=2)
        return json.loads((out / "manifest.json").read_text())["timings"]

    timings = benchmark.pedantic(run, rounds=1, iterations=1)
    ratio = timings["report_seconds"] / timings["wall_seconds"]
    size_mb = (out / "report.html").stat().st_size / 1e6
    benchmark.extra_info.update(
        cells_seconds=timings["wall_seconds"],
        statistics_seconds=timings["tables_seconds"],
        report_seconds=timings["report_seconds"],
        report_over_cells=ratio,
        report_html_mb=size_mb,
    )
    print(
        f"\n{name}: cells {timings['wall_seconds']:.1f} s, report {timings['report_seconds']:.1f} s "
        f"(report.md, figures, report.html), ratio {ratio:.2f}; report.html {size_mb:.1f} MB; "
        f"the statistics between them {timings['tables_seconds']:.1f} s"
    )
    assert ratio <= 1.0
