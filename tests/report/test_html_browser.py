"""report.html in a real browser: Debian's chromium driven by Playwright, from file://, offline.

The browser is the system one (.ci/chromium.sh installs it; Playwright's own download is
never used). Without it, or without Playwright, these tests skip, except under ``CI=true``,
where they fail (as the pdflatex tests do).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from test_html_output import demo_output, sta_output

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
#: as root in a container: no sandbox, no GPU, and none of chromium's own network traffic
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


def _unavailable(why: str) -> None:
    if os.environ.get("CI") == "true":
        pytest.fail(f"{why}: CI must run the browser tests (.ci/chromium.sh installs chromium)")
    pytest.skip(why)


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("playwright is not installed")
    if not Path(CHROMIUM).is_file():
        _unavailable(f"no chromium at {CHROMIUM}")
    profile = tmp_path_factory.mktemp("chromium-profile")
    with sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(
            str(profile), executable_path=CHROMIUM, args=ARGS, headless=True
        )
        yield context
        context.close()


class Page:
    """One opened report page, with the console errors and the requests it tried."""

    def __init__(self, context: Any, out: Path, fragment: str = "") -> None:
        self.errors: list[str] = []
        self.requests: list[str] = []
        self.page = context.new_page()
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.route("**/*", self._route)
        self.page.goto((out / "report.html").as_uri() + (f"#{fragment}" if fragment else ""))
        self.page.wait_for_selector("body[data-ready='1']", timeout=30_000)
        # the plots are drawn when their section is scrolled to
        self.page.locator("#trials").scroll_into_view_if_needed()
        self.page.wait_for_selector("#trials[data-drawn='1']", timeout=30_000)

    def _route(self, route: Any) -> None:
        url = route.request.url
        if url.startswith(("file:", "data:")):
            route.continue_()
        else:
            self.requests.append(url)
            route.abort()

    def visible_column(self, table: str, column: str) -> list[str]:
        return self.page.evaluate(
            """([table, column]) => {
                const box = document.getElementById('table-' + table);
                const heads = [...box.querySelectorAll('th')].map(th => th.title.split(' (')[0]);
                const j = heads.indexOf(column);
                return [...box.querySelectorAll('tbody tr')].map(tr => tr.children[j].textContent);
            }""",
            [table, column],
        )

    def curve(self, plot: str) -> list[Any]:
        return self.page.evaluate(
            "id => document.getElementById(id).data.map(t => [t.name, t.y.slice(0, 50)])", plot
        )


@pytest.fixture(scope="module")
def sta(browser: Any) -> Page:
    return Page(browser, sta_output())


def test_the_page_opens_offline_without_a_console_error(sta: Page) -> None:
    assert sta.errors == []
    assert sta.requests == []
    # every part of the page was built: the tables, the curves, the figures
    assert sta.page.locator("section.table").count() >= 4
    assert sta.page.evaluate("document.getElementById('plot-orientation').data.length") >= 4


def test_choosing_a_segment_type_keeps_only_its_leaderboard_rows(sta: Page) -> None:
    before = sta.visible_column("leaderboard", "segment")
    assert {"thigh", "shank"} <= set(before)
    for segment in ("shank", "thigh"):
        sta.page.select_option("#filter-segment", segment)
        after = sta.visible_column("leaderboard", "segment")
        assert after and set(after) == {segment}
        assert len(after) == before.count(segment)
    sta.page.select_option("#filter-segment", "")
    assert sta.visible_column("leaderboard", "segment") == before


def test_choosing_another_trial_changes_the_error_curves(sta: Page, tmp_path: Path) -> None:
    options = sta.page.eval_on_selector_all("#trial-choice option", "os => os.map(o => o.value)")
    assert len(options) >= 2
    sta.page.select_option("#trial-choice", options[0])
    first = sta.curve("plot-orientation")
    sta.page.select_option("#trial-choice", options[-1])
    last = sta.curve("plot-orientation")
    assert first and last and first != last
    assert sta.curve("plot-joints"), "the knee angles of the trial"
    shot = tmp_path / "report.png"
    sta.page.screenshot(path=str(shot), full_page=False)
    assert shot.stat().st_size > 10_000
    assert sta.errors == [] and sta.requests == []


def test_sorting_a_column_orders_the_rows_numerically(sta: Page) -> None:
    column = "orientation_mean_deg"
    sta.page.click(f"#table-leaderboard th[title^='{column} ']")
    values = [float(v) for v in sta.visible_column("leaderboard", column)]
    assert values == sorted(values)


def test_the_pendulum_page_draws_the_angle_epct_and_backbone(browser: Any, tmp_path: Path) -> None:
    page = Page(browser, demo_output())
    for plot in ("plot-angle", "plot-epct", "plot-backbone"):
        traces = page.curve(plot)
        assert len(traces) >= 3, plot  # the truth and every method of the unit
    assert page.errors == [] and page.requests == []
    page.page.screenshot(path=str(tmp_path / "pendulum.png"))


def test_a_saved_view_reopens_the_page_as_it_was_left(browser: Any) -> None:
    """The filters and the trial go into the address (#view:…); opening that address
    anew applies them before anything is shown."""
    first = Page(browser, sta_output())
    entries = first.page.evaluate("history.length")
    first.page.select_option("#filter-segment", "shank")
    options = first.page.eval_on_selector_all("#trial-choice option", "os => os.map(o => o.text)")
    first.page.select_option("#trial-choice", label=options[-1])
    url = first.page.url
    assert "#view:" in url and "segment=shank" in url
    shown = first.visible_column("leaderboard", "segment")
    curve = first.curve("plot-orientation")
    assert first.page.evaluate("history.length") == entries  # replaced: no entry per choice
    first.page.close()

    again = Page(browser, sta_output(), fragment=url.split("#", 1)[1])
    assert again.page.input_value("#filter-segment") == "shank"
    assert again.visible_column("leaderboard", "segment") == shown == ["shank"] * len(shown)
    chosen = again.page.eval_on_selector("#trial-choice", "s => s.selectedOptions[0].text")
    assert chosen == options[-1]
    assert again.curve("plot-orientation") == curve
    # a section link of the menu is not a view: the filters stay
    again.page.click("nav a[href='#leaderboard']")
    assert again.page.input_value("#filter-segment") == "shank"
    assert again.errors == [] and again.requests == []
    again.page.close()
