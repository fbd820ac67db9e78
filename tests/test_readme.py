"""README: every local file it links or names as a figure exists (they are what a reader clicks)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("readme", ["README.md", "data/README.md"])
def test_readme_local_links_exist(readme):
    text = (ROOT / readme).read_text(encoding="utf-8")
    links = [m for m in re.findall(r"\]\(([^)#\s]+)\)", text) if "://" not in m]
    assert links, f"{readme} links nothing"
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
