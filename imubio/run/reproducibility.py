"""What "the same result" means on another machine: each quantity's tolerance, and comparing two.

A rerun on one machine writes the same bytes. Another CPU, BLAS kernel or thread count rounds
differently in the last bits, and a few steps amplify that (a second derivative by finite
differences, a lag search, a residual analysis): on the twin the largest difference measured
between OpenBLAS's SkylakeX, Haswell and Zen kernels is 1.6e-10 relative in ``results.json``
(docs/testing.md). Every number written is therefore compared by the tolerance of its quantity,
which its unit fixes: far above those differences (10⁴× and more) and far below the noise the
quantity carries (100× and more), so a real change fails and a rounding difference does not.

The unit is read from the key's suffix, as every key of ``results.json`` and ``truth.json``
carries one (``gyro_omega_rmse_dps``, ``delay_error_ms``, ``R_B_S``): see :data:`UNITS`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from imubio.errors import ImubioError

#: unit → (absolute tolerance in that unit, why it is the right size). "1" is a plain ratio or a
#: rotation-matrix element; "rel" scales with the value (sensitivities, which span decades).
TOLERANCES: dict[str, tuple[float, str]] = {
    "deg": (1e-4, "R_B_S's predicted 1σ is 0.04°, misalignment goal 0.2°"),
    "deg/s": (1e-4, "gyro noise 0.3 °/s rms a sample; ω RMSE goal 0.75 °/s"),
    "rad/s": (2e-6, "the same as 1e-4 °/s"),
    "m/s2": (1e-5, "accelerometer noise 0.008 m/s² rms a sample; force RMSE goal 0.05 m/s²"),
    "mg": (1e-3, "accelerometer offset goal 1 mg"),
    "%": (1e-4, "sensitivity goals 0.1 % and 0.3 %, noise goals 5 % and 25 %"),
    "ms": (1e-4, "delay goal 0.2 ms"),
    "s": (1e-7, "delay goal 0.2 ms"),
    "m": (1e-6, "marker noise 0.1 mm"),
    "mm": (1e-3, "marker noise 0.1 mm"),
    "Hz": (1e-4, "cut-offs of a few Hz chosen on a grid of 0.5 Hz"),
    "V": (1e-6, "the ADC's step is 1.2 mV"),
    "1": (1e-7, "a rotation-matrix element of 1e-7 turns a vector by 6e-6°; Pearson r goal 0.999"),
    "rel": (1e-6, "relative: sensitivity goal 0.1 %"),
}

#: key suffix → unit, longest first wins (``_deg_s`` before ``_s``, ``_ms`` before ``_s``).
UNITS: dict[str, str] = {
    "_deg_s": "deg/s", "_dps": "deg/s", "_deg": "deg", "_rad_s": "rad/s", "_radps": "rad/s",
    "_m_s2": "m/s2", "_mps2": "m/s2", "_mg": "mg", "_pct": "%", "_ms": "ms", "_s": "s",
    "_mm": "mm", "_m": "m", "_hz": "Hz", "_V": "V", "_r": "1",
    "_V_per_mps2": "rel", "_V_per_radps": "rel", "_V_per_m_s2": "rel", "_V_per_rad_s": "rel",
    "_V_per_g": "rel", "_mV_per_deg_s": "rel", "_mV_per_g": "rel", "_rtHz": "rel",
    "R_B_S": "1", "R_W_G": "1", "lab_up_G": "1", "axis_in_S": "1", "up_in_S": "1",
}

#: column-name prefix → unit, for tables whose columns name the quantity, not the unit (the
#: twin's truth series: ``omega_B_x`` in rad/s, ``f_com_B_x`` in m/s², ``q_G_B_w``, ``p_com_G_x`` in m).
COLUMN_UNITS: dict[str, str] = {"omega_": "rad/s", "f_": "m/s2", "q_": "1", "p_": "m"}

#: Significant digits of every float ``results.json`` holds (:func:`imubio.run.results.dumps`): the
#: finest tolerance above is 1e-6 of its value, and cross-machine differences are below 1e-9.
DIGITS = 6


class CompareError(ImubioError):
    """Two results cannot be compared (a file is missing or is not a results document)."""


def unit_of(key: str) -> str:
    """The unit a key's suffix (or a table column's prefix) names, else ``"rel"`` (compared
    relative to its value).

    >>> unit_of("gyro_omega_rmse_dps"), unit_of("delay_error_ms"), unit_of("duration_s"), unit_of("seed")
    ('deg/s', 'ms', 's', 'rel')
    >>> unit_of("f_com_B_x"), unit_of("omega_B_z")
    ('m/s2', 'rad/s')
    """
    hits = [s for s in UNITS if key.endswith(s) or key == s]
    if hits:
        return UNITS[max(hits, key=len)]
    return next((u for prefix, u in COLUMN_UNITS.items() if key.startswith(prefix)), "rel")


def written_step(value: float, digits: int = DIGITS) -> float:
    """One unit in the last of ``digits`` significant digits of ``value``: what rounding for
    writing may move it by.

    >>> written_step(0.41234), written_step(231.5)
    (1e-06, 0.001)
    """
    if value == 0 or not math.isfinite(value):
        return 0.0
    return 10.0 ** (math.floor(math.log10(abs(value))) - digits + 1)


def tolerance(key: str, a: float, b: float, digits: int | None = DIGITS) -> float:
    """How far ``a`` and ``b`` of quantity ``key`` may differ and still be the same result: the
    unit's tolerance (:data:`TOLERANCES`) plus, when the numbers were written at ``digits``
    significant digits, one step of the last digit (a value on a rounding boundary)."""
    unit = unit_of(key)
    tol, _ = TOLERANCES[unit]
    size = max(abs(a), abs(b))
    base = tol * size if unit == "rel" else tol
    step = written_step(size, digits) if digits else 0.0
    return max(base, 1e-300) + step


@dataclass(frozen=True)
class Difference:
    """One number of two documents: where (``path``), both values, and the tolerance."""

    path: str
    a: object
    b: object
    tolerance: float | None  # None: not a number (a string, a missing key, another shape)

    @property
    def amount(self) -> float:
        if self.tolerance is None:
            return math.inf
        return abs(self.a - self.b)

    @property
    def within(self) -> bool:
        return self.tolerance is not None and self.amount <= self.tolerance

    @property
    def key(self) -> str:
        """The quantity: the path's last name, trial names and list positions left out."""
        leaf = self.path.rsplit("/", 1)[-1]
        return leaf.split("[", 1)[0]


def compare(a, b, digits: int | None = DIGITS, path: str = "", key: str = "") -> list[Difference]:
    """Every place where two JSON documents differ: numbers by their quantity's tolerance,
    anything else exactly. Equal numbers are not listed.

    Examples
    --------
    >>> d = compare({"rmse_dps": 0.412, "n": 3}, {"rmse_dps": 0.41205, "n": 3})
    >>> [(x.path, x.within) for x in d]
    [('/rmse_dps', True)]
    >>> compare({"rmse_dps": 0.412}, {"rmse_dps": 0.422})[0].within
    False
    """
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in list(a) + [k for k in b if k not in a]:
            if k not in a or k not in b:
                out.append(Difference(f"{path}/{k}", a.get(k, "(missing)"), b.get(k, "(missing)"), None))
            else:
                out += compare(a[k], b[k], digits, f"{path}/{k}", k)
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [Difference(path, f"{len(a)} items", f"{len(b)} items", None)]
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True))
                for d in compare(x, y, digits, f"{path}[{i}]", key)]
    number = (int, float)
    if isinstance(a, number) and isinstance(b, number) and not isinstance(a, bool) and not isinstance(b, bool):
        if a == b:
            return []
        if isinstance(a, int) and isinstance(b, int):   # counts (samples, trials) agree exactly
            return [Difference(path, a, b, 0.0)]
        return [Difference(path, float(a), float(b), tolerance(key, float(a), float(b), digits))]
    return [] if a == b else [Difference(path, a, b, None)]


def table_differences(a: str | Path, b: str | Path) -> list[Difference]:
    r"""Every value of two CSV tables (one header line, numbers below) that differs, by its
    column's tolerance plus one step of the digits written (read from the text).

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     x, y = Path(tmp, "x.csv"), Path(tmp, "y.csv")
    ...     _ = x.write_text("time_s,f_com_B_x\n0.00,9.8061\n0.01,9.8100\n")
    ...     _ = y.write_text("time_s,f_com_B_x\n0.00,9.8062\n0.01,9.8100\n")
    ...     [(d.path, d.within) for d in table_differences(x, y)]
    [('y.csv/f_com_B_x[0]', True)]
    """
    import numpy as np  # numpy only for arrays (the comparison of plain numbers runs without it)

    a, b = Path(a), Path(b)
    text_a, text_b = a.read_text(encoding="utf-8"), b.read_text(encoding="utf-8")
    if text_a == text_b:
        return []
    head_a, head_b = text_a.split("\n", 1)[0], text_b.split("\n", 1)[0]
    if head_a != head_b:
        return [Difference(f"{b.name}/(header)", head_a, head_b, None)]
    x, y = (np.loadtxt(t.splitlines()[1:], delimiter=",", ndmin=2) for t in (text_a, text_b))
    if x.shape != y.shape:
        return [Difference(f"{b.name}/(rows)", f"{len(x)} rows", f"{len(y)} rows", None)]
    first = text_b.splitlines()[1].split(",")
    out = []
    for j, col in enumerate(head_b.split(",")):
        cell = first[j]
        step = 10.0 ** -len(cell.split(".")[1]) if "." in cell and "e" not in cell.lower() else 0.0
        tol, _ = TOLERANCES[unit_of(col)]
        for i in np.flatnonzero(x[:, j] != y[:, j]):
            size = max(abs(x[i, j]), abs(y[i, j]))
            limit = (tol * size if unit_of(col) == "rel" else tol) + step
            out.append(Difference(f"{b.name}/{col}[{i}]", float(x[i, j]), float(y[i, j]), limit))
    return out


def file_differences(a: str | Path, b: str | Path, digits: int | None = None) -> list[Difference]:
    """How two files differ: CSV tables by :func:`table_differences`, JSON documents by
    :func:`compare` (``digits``: the significant digits they were written at, if fewer than
    the tolerances' own), anything else (C3D, text, images) by its bytes."""
    a, b = Path(a), Path(b)
    if a.read_bytes() == b.read_bytes():
        return []
    if b.suffix == ".csv":
        try:
            return table_differences(a, b)
        except (ValueError, IndexError):
            pass
    if b.suffix == ".json":
        try:
            return compare(json.loads(a.read_text(encoding="utf-8")), json.loads(b.read_text(encoding="utf-8")),
                           digits, path=b.name)
        except ValueError:
            pass
    return [Difference(b.name, "(bytes)", "(other bytes)", None)]


def load_results(path: str | Path) -> dict:
    """``results.json``, or the one inside a run folder; a clear error if it is neither."""
    path = Path(path)
    file = path / "results.json" if path.is_dir() else path
    try:
        doc = json.loads(file.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CompareError(f"{file} not found: give a results.json or a folder `imubio run` wrote") from None
    except ValueError as err:
        raise CompareError(f"{file} is not JSON ({err}); give a results.json") from None
    if not isinstance(doc, dict) or doc.get("format") != "imubio results":
        raise CompareError(f"{file} is not an imubio results.json (its 'format' is not 'imubio results')")
    return doc


def summary(diffs: list[Difference]) -> list[str]:
    """One line a quantity: the largest difference, where, and its tolerance."""
    worst: dict[str, Difference] = {}
    for d in diffs:
        if d.key not in worst or d.amount / (d.tolerance or 1e-300) > \
                worst[d.key].amount / (worst[d.key].tolerance or 1e-300):
            worst[d.key] = d
    lines = []
    for key in sorted(worst):
        d = worst[key]
        if d.tolerance is None:
            lines.append(f"DIFFERS  {d.path}: {d.a!r} / {d.b!r}")
        else:
            unit = unit_of(key)
            verdict = "ok     " if d.within else "BEYOND "
            lines.append(f"{verdict}  {key}: largest difference {d.amount:.3g} "
                         f"({'relative ' if unit == 'rel' else ''}tolerance {d.tolerance:.3g}"
                         f"{'' if unit in ('rel', '1') else ' ' + unit}) at {d.path}")
    return lines


def compare_results(a_path, b_path) -> tuple[bool, list[str]]:
    """``imubio compare A B``: whether two results agree within tolerance, and the lines to print."""
    a, b = load_results(a_path), load_results(b_path)
    diffs = compare(a, b)
    ok = all(d.within for d in diffs)
    lines = summary(diffs) or ["identical"]
    n = sum(not d.within for d in diffs)
    lines.append("the same results within tolerance (docs/testing.md)" if ok else
                 f"{n} value(s) beyond tolerance or different (docs/testing.md gives each tolerance)")
    return ok, lines
