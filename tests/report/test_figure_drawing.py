"""Figures drawn on worker processes: the same files as drawn one by one, and none lost."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from functools import partial
from pathlib import Path

import matplotlib.pyplot as plt

from segpose.report import figures as F
from segpose.report.figure_sets import _draw, drawing_in_parallel, embed, later


def _panel(text: str, path: Path) -> str:
    """A small figure through the report's own save (layout, tight box, PNG and PDF)."""
    fig, ax = plt.subplots(figsize=(2.5, 2), layout="constrained")
    ax.plot([0, 1, 2], [0, float(len(text)), 1])
    ax.set_title(f"panel {text} θₑ − θₘ")
    ax.set_xlabel("time (s)")
    F.save(fig, path)
    return f"caption {text}"


def _dies_in_a_worker(parent: int, path: Path) -> str:
    if os.getpid() != parent:
        os._exit(3)  # as a worker killed by the kernel would
    return _panel("survivor", path)


def _fails(path: Path) -> str:
    raise ValueError("no data to draw")


def _draw_all(figs: Path, workers: int, extra: list | None = None) -> tuple[list, dict]:
    figs.mkdir()
    md: list[str] = []
    captions: dict[str, str] = {}
    with drawing_in_parallel(md, captions, figs, workers=workers):
        for name, fn in extra or []:
            _draw(md, captions, figs, name, fn)
        for i in range(4):
            _draw(md, captions, figs, f"f{i}.png", partial(_panel, "x" * (i + 1)))
    return md, captions


def test_parallel_drawing_writes_the_files_serial_drawing_writes(tmp_path: Path) -> None:
    md1, captions1 = _draw_all(tmp_path / "serial", 1)
    md2, captions2 = _draw_all(tmp_path / "parallel", 2)
    assert md1 == md2 and captions1 == captions2
    assert [line for line in md1 if line] == [
        embed(f"f{i}.png", f"caption {'x' * (i + 1)}") for i in range(4)
    ]
    for i in range(4):
        for ext in ("png", "pdf"):
            one = (tmp_path / "serial" / f"f{i}.{ext}").read_bytes()
            two = (tmp_path / "parallel" / f"f{i}.{ext}").read_bytes()
            assert one == two, f"f{i}.{ext}"


def test_a_figure_that_fails_is_reported_and_the_others_drawn(tmp_path: Path) -> None:
    md, captions = _draw_all(tmp_path / "f", 2, [("bad.png", _fails)])
    assert "(figure bad.png could not be drawn: ValueError: no data to draw)" in md
    assert sorted(captions) == [f"f{i}.png" for i in range(4)]


def test_a_worker_that_dies_loses_no_figure(tmp_path: Path) -> None:
    dies = partial(_dies_in_a_worker, os.getpid())
    md, captions = _draw_all(tmp_path / "d", 2, [("dies.png", dies)])
    text = "\n".join(md)
    assert "could not be drawn" not in text
    assert captions["dies.png"] == "caption survivor"
    for name in ("dies", "f0", "f1", "f2", "f3"):
        assert (tmp_path / "d" / f"{name}.png").is_file()
        assert (tmp_path / "d" / f"{name}.pdf").read_bytes().startswith(b"%PDF")


def test_a_named_figure_is_drawn_by_the_worker_that_imports_it(tmp_path: Path) -> None:
    styles = F.method_styles(["p0/e", "p1/e"], {"p0/e": "p0[x=1]/e"})
    key = later("figures.methods_key", styles)
    assert pickle.loads(pickle.dumps(key)) == key
    for workers in (1, 2):
        figs = tmp_path / str(workers)
        figs.mkdir()
        md: list[str] = []
        captions: dict[str, str] = {}
        with drawing_in_parallel(md, captions, figs, workers=workers):
            _draw(md, captions, figs, "k.png", key)
        assert captions["k.png"].startswith("Key of the all-methods figures")
    assert (tmp_path / "1" / "k.png").read_bytes() == (tmp_path / "2" / "k.png").read_bytes()


def test_planning_the_figures_imports_no_matplotlib() -> None:
    """The report's own process names the figures (``later``) and never imports matplotlib:
    the workers would wait 1-2 s for it before their first figure."""
    code = (
        "import sys\n"
        "import segpose.report, segpose.report.document, segpose.report.figure_sets as fs\n"
        "from segpose.report.styles import method_styles\n"
        "fs.later('figures.overview', {}, method_styles(['a/b']), 'u')\n"
        "sys.exit(1 if 'matplotlib' in sys.modules else 0)\n"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
