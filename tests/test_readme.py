"""README and docs/: every local file they link or name as a figure exists (what a reader clicks);
README stays a front page that reaches every docs/ page; its headline table is the committed results."""

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


DOC_PAGES = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md"))


@pytest.mark.parametrize("readme", ["README.md", "data/README.md", *DOC_PAGES])
def test_readme_local_links_exist(readme):
    text = (ROOT / readme).read_text(encoding="utf-8")
    links = [m for m in re.findall(r"\]\(([^)#\s]+)\)", text) if "://" not in m]
    assert links or readme.startswith("docs/"), f"{readme} links nothing"
    missing = [m for m in links if not ((ROOT / readme).parent / m).exists()]
    assert not missing, f"{readme} links files that do not exist: {missing}"


def test_readme_figure_names_are_written_by_the_notebooks():
    # Figure names the README's notebook table promises must be files in figures/.
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    names = set(re.findall(r"`(fig(?:_|3[ab]_)[\w<>]+)`", text))
    assert names
    for name in names:
        pattern = name.replace("<trial>", "*")
        assert list((ROOT / "figures").glob(f"{pattern}.png")), f"README names {name}, not in figures/"
        assert list((ROOT / "figures").glob(f"{pattern}.pdf")), f"README names {name}, no PDF in figures/"


def test_readme_headline_table_is_the_committed_results():
    # README's headline numbers are written from notebooks/results.json by imubio.report.headline
    # (make reproduce writes both); tests/test_results.py checks that file is the default
    # study's as the library computes it now. So a rerun that moves a number cannot leave
    # the README behind, and no number is parsed back from a notebook's printed text.
    from imubio.report import headline
    from imubio.run import results

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    doc = results.load(headline.RESULTS)
    assert headline.current_block(text) == headline.table(doc), \
        "README's headline table is stale: run python -m imubio.report.headline (make reproduce does)"


def test_headline_table_shows_every_goal_and_its_measured_value():
    from imubio.chains import validation
    from imubio.report import headline
    from imubio.run import results

    doc = results.load(headline.RESULTS)
    used = {k for row in headline.ROWS for cell in row for k in re.findall(r"\{(\w+)[:}]", cell)}
    assert set(validation.GOALS) <= used
    # A moved number moves the table: the table is made from the document, not fixed text.
    moved = json.loads(json.dumps(doc))
    moved["truth_errors"]["gyro_omega_rmse_dps"] = 0.61
    assert "| 0.61 °/s, " in headline.table(moved) and "| 0.61 °/s, " not in headline.table(doc)


def test_headline_render_replaces_only_between_the_markers(tmp_path):
    from imubio.report import headline
    from imubio.run import results

    doc = results.load(headline.RESULTS)
    text = f"# x\n\nbefore\n\n{headline.START}\nold\n{headline.END}\n\nafter\n"
    out = headline.render(text, doc)
    assert out.startswith("# x\n\nbefore\n\n") and out.endswith("\n\nafter\n") and "old" not in out
    assert headline.render(out, doc) == out
    with pytest.raises(headline.HeadlineError, match="exactly one headline table"):
        headline.render("no markers", doc)
    readme = tmp_path / "README.md"
    readme.write_text(text, encoding="utf-8")
    assert headline.main(["--readme", str(readme), "--check"]) == 1
    assert headline.main(["--readme", str(readme)]) == 0
    assert readme.read_text(encoding="utf-8") == out
    assert headline.main(["--readme", str(readme), "--check"]) == 0


def test_readme_is_a_front_page_that_links_every_docs_page():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 150
    linked = set(re.findall(r"\]\((docs/[^)#\s]+\.md)\)", text))
    assert linked == set(DOC_PAGES), f"docs pages README does not link: {set(DOC_PAGES) - linked}"


def test_book_contents_hold_every_notebook_and_docs_page():
    # make book builds only what book/_toc.yml lists: a page left out would not be on the site.
    import yaml

    toc = yaml.safe_load((ROOT / "book" / "_toc.yml").read_text(encoding="utf-8"))
    files = {toc["root"]} | {c["file"] for part in toc["parts"] for c in part["chapters"]}
    expected = {str(p.relative_to(ROOT).with_suffix("")) for p in
                [*(ROOT / "notebooks").glob("*.ipynb"), *(ROOT / "docs").glob("*.md")]}
    assert expected | {"README"} <= files, f"not in book/_toc.yml: {expected - files}"
