"""The report is no slower than the computation it reports (issue 20, item 5).

Run with ``.venv/bin/pytest benchmarks/bench_report.py --benchmark-only -s -p no:cacheprovider``
(``make demo``'s matrix: senesh2009, 720 cells; about 2.5 minutes on the 2-core machine, more
when it is shared). ``SEGPOSE_BENCH_REPORT=demo`` runs the 48-cell demo instead, and
``SEGPOSE_BENCH_REPORT=sta-opendata`` the real-bone matrix (with ``../shared/data``), whose
report is slower than its cells (README, "Benchmarks": 1.04-1.23; its 594 cells take 6-7 s,
and its report's tables test every cell's error curve for SPM).

Each run computes the cells (``manifest.json`` ``timings.wall_seconds``: loading, planning,
computing) and then the whole report, ``report.md`` with its tables, the static figures and
``report.html``, which :func:`segpose.report.build_report` times itself
(``timings.report_seconds``). Both are measured in the same run, one after the other, so the
ratio is meaningful on the shared machine. Asserted: the median ``report_seconds`` of
:data:`ROUNDS` runs over their median ``wall_seconds`` ≤ 1 (measured 0.60-0.72: README,
"Benchmarks").
Between the two, the run computes the statistics of the comparisons (``tables_seconds``:
F-tests, t-tests, mixed models, ``build_tables``); they are in neither time and printed
beside them.
"""

from __future__ import annotations

import json
import os
import statistics
from pathlib import Path

from segpose.plan import load_experiment
from segpose.runner import run_experiment

#: Runs, each cells then report in a fresh folder: the machine is shared, and one run's
#: ratio moves by ±0.1 with the same code; the medians of 3 are the measure (about 2.5
#: minutes in all).
ROUNDS = int(os.environ.get("SEGPOSE_BENCH_ROUNDS", "3"))


def test_report_takes_at_most_the_cells_time(benchmark, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    name = os.environ.get("SEGPOSE_BENCH_REPORT", "senesh2009")
    root = Path(__file__).resolve().parents[1] / "experiments"
    experiment = load_experiment(root / f"{name}.toml", max_cells=None)
    runs: list[dict[str, float]] = []

    def run() -> None:
        out = tmp_path / f"{name}-{len(runs)}"
        run_experiment(experiment, out, workers=2)
        runs.append(json.loads((out / "manifest.json").read_text())["timings"])

    benchmark.pedantic(run, rounds=ROUNDS, iterations=1)
    cells = statistics.median(t["wall_seconds"] for t in runs)
    report = statistics.median(t["report_seconds"] for t in runs)
    ratio = report / cells
    size_mb = (tmp_path / f"{name}-0" / "report.html").stat().st_size / 1e6
    benchmark.extra_info.update(
        cells_seconds=cells,
        statistics_seconds=statistics.median(t["tables_seconds"] for t in runs),
        report_seconds=report,
        report_over_cells=ratio,
        report_html_mb=size_mb,
        each_run=[(t["wall_seconds"], t["report_seconds"]) for t in runs],
    )
    each = ", ".join(f"{t['report_seconds'] / t['wall_seconds']:.2f}" for t in runs)
    print(
        f"\n{name}: median of {len(runs)} runs: cells {cells:.1f} s, report {report:.1f} s "
        f"(report.md, figures, report.html), ratio {ratio:.2f} (each run: {each}); "
        f"report.html {size_mb:.1f} MB; the statistics between them "
        f"{statistics.median(t['tables_seconds'] for t in runs):.1f} s"
    )
    assert ratio <= 1.0
