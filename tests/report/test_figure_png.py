"""The page's copy of a figure made from the rendered pixels equals the one made from the file."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
from figure_data import panels_figure
from PIL import Image

from segpose.report import figures as F
from segpose.report.html import figure_png


def test_the_copy_remembered_at_save_time_is_the_one_decoded_from_the_file(tmp_path: Path) -> None:
    path = tmp_path / "f.png"
    F.save(panels_figure(), path)
    key = str(path.resolve())
    assert key in figure_png._REMEMBERED  # save made the copy from its canvas
    with Image.open(path) as im:
        from_file = figure_png.page_png(im)
    assert figure_png.take(path) == from_file
    assert key not in figure_png._REMEMBERED  # taken once


def test_a_changed_file_is_read_again(tmp_path: Path) -> None:
    path = tmp_path / "f.png"
    F.save(panels_figure(), path)
    other = tmp_path / "g.png"
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1], [1, 0])
    fig.savefig(other, dpi=100)
    plt.close(fig)
    path.write_bytes(other.read_bytes())  # the file is no longer the one remembered
    with Image.open(path) as im:
        from_file = figure_png.page_png(im)
    assert figure_png.take(path) == from_file


def test_the_copy_crosses_processes_through_handed_over_and_receive(tmp_path: Path) -> None:
    path = tmp_path / "f.png"
    F.save(panels_figure(), path)
    sent = figure_png.handed_over(path)
    assert list(sent) == [str(path.resolve())] and figure_png.handed_over(path) == {}
    figure_png.receive(sent)
    with Image.open(path) as im:
        assert figure_png.take(path) == figure_png.page_png(im)
