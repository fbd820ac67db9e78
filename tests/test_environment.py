"""environment.txt: every pin has a wheel for each Python and platform README names.

Checked without the interpreters: ``pip download --only-binary :all: --python-version X
--platform P`` asks the package index for a wheel of each pin for that interpreter and
platform (slow: it downloads them; `make test-slow`, which has the registries in CI).
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: platform name → pip's --platform tags (a wheel for any of them installs there). Linux: glibc 2.28
#: (RHEL 8, Debian 10) and newer, so every manylinux_2_x up to 28 (pip matches the tags it is given
#: exactly; deno's wheel is manylinux_2_27).
PLATFORMS = {
    "linux": [f"manylinux_2_{minor}_x86_64" for minor in range(28, 16, -1)] + ["manylinux2014_x86_64",
                                                                             "linux_x86_64"],
    "macos": ["macosx_14_0_arm64"],
    "windows": ["win_amd64"],
}
#: 3.11.5: soupsieve 4.1.5 (BeautifulSoup's, for nbconvert) needs at least that
PYTHONS = ("3.11.5", "3.12", "3.13")
#: Pins with no wheel somewhere, as README's "Python versions" says (checked both ways: a pin
#: that gains its wheel fails here too, so that README is corrected). OpenSim's pip package has
#: no macOS wheel; it serves only the optional OpenSim checks (`make test-slow`).
KNOWN_MISSING: dict[tuple[str, str], set[str]] = {
    (python, "macos"): {"opensim==4.6"} for python in PYTHONS}


def pins() -> list[str]:
    lines = (ROOT / "environment.txt").read_text(encoding="utf-8").splitlines()
    return [ln.strip() for ln in lines if ln.strip() and not ln.startswith(("#", "-"))]


def test_pins_are_exact():
    assert pins() and all(re.fullmatch(r"[A-Za-z0-9_.\-]+==[A-Za-z0-9_.]+", p) for p in pins())


def _missing(python: str, platform: str, dest: Path) -> set[str]:
    def download(reqs: list[str]) -> subprocess.CompletedProcess:
        tags = [a for tag in PLATFORMS[platform] for a in ("--platform", tag)]
        return subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary", ":all:",
                               "--python-version", python, *tags, "-d", str(dest), "-q",
                               "--disable-pip-version-check", *reqs], capture_output=True, text=True)

    if download(pins()).returncode == 0:
        return set()
    return {p for p in pins() if download([p]).returncode != 0}


@pytest.mark.slow
@pytest.mark.parametrize("platform", sorted(PLATFORMS))
@pytest.mark.parametrize("python", PYTHONS)
def test_every_pin_has_a_wheel(python, platform, tmp_path_factory):
    dest = tmp_path_factory.getbasetemp() / "wheels"       # shared: pure-Python wheels once
    missing = _missing(python, platform, dest)
    assert missing == KNOWN_MISSING.get((python, platform), set()), (
        f"Python {python} on {platform}: no wheel for {sorted(missing)}; README's 'Python versions' "
        "and KNOWN_MISSING must say so")
