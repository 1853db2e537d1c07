"""report.html opens to interactive in under 2 s in headless Chromium, and weighs ≤ 15 MB.

Run with ``.venv/bin/pytest benchmarks/bench_report_html.py --benchmark-only -s -p no:cacheprovider``
after ``make demo`` (results/senesh2009) and ``segpose reproduce sta-opendata --out
results/sta`` (the README's commands); ``SEGPOSE_BENCH_OUTPUTS=dir1:dir2`` names other output directories.
Needs Debian's chromium (.ci/chromium.sh) and Playwright; skips without them.

Open-to-interactive: from the navigation's start to the end of the page's script, when
every table and filter is built and answers (``window.segposeReadyMs``, the page's
``performance.now()`` then): reading the file and parsing the 5 MB of plotly.js and the data
included. The per-trial plots are drawn when their section is scrolled to, and the figures
decoded then (lazy), so they are not in this time.
Each round opens the page in a fresh tab from ``file://``, every request but ``file:``
aborted (there are none).
"""

from __future__ import annotations

import os
import statistics
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = (ROOT / "results" / "senesh2009", ROOT / "results" / "sta")
CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def _outputs() -> list[Path]:
    named = os.environ.get("SEGPOSE_BENCH_OUTPUTS")
    dirs = [Path(d).resolve() for d in named.split(":")] if named else list(DEFAULT)
    return [d for d in dirs if (d / "report.html").is_file()]


@pytest.mark.parametrize("out", _outputs() or [None], ids=lambda d: d.name if d else "none")
def test_report_page_opens_in_under_2_s(benchmark, out: Path | None, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    if out is None:
        pytest.skip(
            "no report.html: run `make demo` and `segpose reproduce sta-opendata --out results/sta`"
        )
    sync_playwright = pytest.importorskip("playwright.sync_api").sync_playwright
    if not Path(CHROMIUM).is_file():
        pytest.skip(f"no chromium at {CHROMIUM} (.ci/chromium.sh installs it)")
    page_file = out / "report.html"
    with sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            str(tmp_path / "profile"), executable_path=CHROMIUM, args=ARGS, headless=True
        )
        errors: list[str] = []
        marks: list[dict[str, float]] = []

        def open_once() -> float:
            page = ctx.new_page()
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.route(
                "**/*",
                lambda r: (
                    r.continue_() if r.request.url.startswith(("file:", "data:")) else r.abort()
                ),
            )
            page.goto(page_file.as_uri())
            page.wait_for_selector("body[data-ready='1']", timeout=60_000)
            ms = float(page.evaluate("window.segposeReadyMs"))
            marks.append(
                page.evaluate(
                    "Object.fromEntries(performance.getEntriesByType('mark')"
                    ".map(m => [m.name, Math.round(m.startTime)]))"
                )
            )
            page.close()
            return ms

        open_once()  # warm the browser process (first launch of its renderer)
        times: list[float] = []
        benchmark.pedantic(lambda: times.append(open_once()), rounds=5, iterations=1)
        ctx.close()
    median_s = statistics.median(times) / 1000
    size_mb = page_file.stat().st_size / 1e6
    benchmark.extra_info.update(open_to_interactive_s=median_s, size_mb=size_mb)
    print(f"\nmarks of the last round (ms since navigation start): {marks[-1]}")
    print(
        f"\n{out}: report.html {size_mb:.1f} MB, open to interactive {median_s:.2f} s (median of 5)"
    )
    assert not errors
    assert size_mb <= 15
    assert median_s < 2.0
