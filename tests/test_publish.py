"""imubio.run.publish: make reproduce keeps a figure that looks the same, replaces one that does not."""

from __future__ import annotations

import base64
import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import nbformat  # noqa: E402

from imubio.report import figures  # noqa: E402
from imubio.run import publish


def _figure(folder, y_end: float) -> None:
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1, 2], [0, 1, y_end])
    figures.save(fig, "fig_a", folder=folder, formats=("png", "pdf"))


def test_a_figure_that_looks_the_same_is_kept_and_one_that_moved_is_replaced(tmp_path):
    old, new = tmp_path / "figures", tmp_path / "work"
    _figure(old, 2.0)
    before = {p.name: p.read_bytes() for p in old.iterdir()}
    _figure(new, 2.0 + 1e-12)             # another CPU's rounding: kept, PNG and PDF
    assert publish.move_figures(new, old) == []
    assert {p.name: p.read_bytes() for p in old.iterdir()} == before
    _figure(new, 2.2)                     # a curve that moved: replaced, PNG and PDF
    assert publish.move_figures(new, old) == ["fig_a.pdf", "fig_a.png"]
    assert (old / "fig_a.png").read_bytes() != before["fig_a.png"]
    assert not list(new.iterdir())


def _notebook(path, y_end: float, text: str) -> None:
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1, 2], [0, 1, y_end])
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    cell = nbformat.v4.new_code_cell("show()", outputs=[
        nbformat.v4.new_output("display_data", data={"image/png": base64.b64encode(buf.getvalue()).decode()}),
        nbformat.v4.new_output("stream", name="stdout", text=text)])
    cell.id = "shown"               # as the suite's notebooks keep theirs: ids do not change on a run
    nbformat.write(nbformat.v4.new_notebook(cells=[cell]), str(path))


def test_a_notebook_keeps_its_stored_image_when_the_picture_is_the_same(tmp_path):
    stored, new = tmp_path / "stored.ipynb", tmp_path / "new.ipynb"
    _notebook(stored, 2.0, "RMSE 0.41 °/s\n")
    _notebook(new, 2.0 + 1e-12, "RMSE 0.41 °/s\n")
    assert publish.keep_stored_images(new, stored)
    assert new.read_bytes() == stored.read_bytes()
    _notebook(new, 2.0 + 1e-12, "RMSE 0.42 °/s\n")      # the image is kept, the changed text stays
    assert not publish.keep_stored_images(new, stored)
    assert "0.42" in new.read_text()
    _notebook(new, 2.5, "RMSE 0.41 °/s\n")              # a changed picture is not replaced by the old one
    assert not publish.keep_stored_images(new, stored)
