"""Moving ``make reproduce``'s figures and notebooks into place without churning what looks the same.

Figures cannot be made byte-stable across CPUs: a PDF stores its curves' coordinates, and a
rounding difference in the 15th digit of a sample (another BLAS kernel) moves one of them in the
last printed digit; a PNG's anti-aliasing turns it into a grey level of a few pixels. On the
twin, OpenBLAS's Haswell kernels change 18 PDFs and 2 PNGs against SkylakeX's, and in those PNGs
at most 16 pixels by one level of 255. So a figure is compared by its picture: where the new PNG
matches the one in place pixel for pixel within :data:`PIXEL_TOLERANCE`, the figure in place (PNG
and its PDF/SVG) is kept; a figure that looks different replaces it. Notebook outputs get the
same rule for their embedded PNGs, and must equal the stored ones in everything else.
"""

from __future__ import annotations

import base64
import io
import json
import os
from pathlib import Path

import numpy as np

#: Largest difference of any pixel's channel, in levels of 255, that still counts as the same
#: picture: rounding moves anti-aliased edges by one level; a curve that really moves by even a
#: tenth of a pixel changes its edge pixels by 25 levels and more.
PIXEL_TOLERANCE = 2


def _pixels(png: bytes) -> np.ndarray:
    from PIL import Image  # Pillow only when figures are compared

    with Image.open(io.BytesIO(png)) as im:
        return np.asarray(im.convert("RGBA"), dtype=np.int16)


def images_match(png_a: bytes, png_b: bytes, tolerance: int = PIXEL_TOLERANCE) -> bool:
    """Whether two PNG images are the same picture: same size, every channel of every pixel
    within ``tolerance`` levels of 255.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> def png(y):
    ...     fig, ax = plt.subplots(figsize=(2, 2)); ax.plot([0, 1], [0, y])
    ...     buf = io.BytesIO(); fig.savefig(buf, format="png"); plt.close(fig); return buf.getvalue()
    >>> images_match(png(1.0), png(1.0 + 1e-12)), images_match(png(1.0), png(1.05))
    (True, False)
    """
    if png_a == png_b:
        return True
    try:
        a, b = _pixels(png_a), _pixels(png_b)
    except OSError:      # not a PNG Pillow can read: compared by bytes only
        return False
    return a.shape == b.shape and int(np.abs(a - b).max()) <= tolerance


def move_figures(new: Path, target: Path) -> list[str]:
    """Move every file of ``new`` into ``target``, keeping a figure in ``target`` whose picture is
    unchanged (its PNG matches, :func:`images_match`); returns the names moved in (the rest were
    kept as they were).

    A figure's PDF or SVG follows its PNG's verdict; a figure written without a PNG replaces
    the one in place unless the bytes are equal.
    """
    target.mkdir(parents=True, exist_ok=True)
    same_picture = set()
    for png in sorted(new.glob("*.png")):
        old = target / png.name
        if old.is_file() and images_match(png.read_bytes(), old.read_bytes()):
            same_picture.add(png.stem)
    moved = []
    for path in sorted(new.iterdir()):
        old = target / path.name
        if old.is_file() and (path.stem in same_picture or path.read_bytes() == old.read_bytes()):
            path.unlink()
            continue
        os.replace(path, old)
        moved.append(path.name)
    return moved


def _outputs(nb: dict) -> list[dict]:
    return [o for c in nb.get("cells", []) for o in c.get("outputs", [])]


def keep_stored_images(new_path: Path, stored_path: Path) -> bool:
    """Put ``stored_path``'s embedded PNGs into the notebook at ``new_path`` where they match.

    Only when both notebooks have the same cells with as many outputs each: then each
    ``image/png`` whose picture matches (:func:`images_match`) is taken from the stored
    notebook, so a rerun on another CPU leaves the file as it was (any text that changed stays
    changed). Returns whether the new notebook now equals the stored one byte for byte.
    """
    if not stored_path.is_file():
        return False
    new_text, stored_text = new_path.read_text(encoding="utf-8"), stored_path.read_text(encoding="utf-8")
    if new_text == stored_text:
        return True
    new, stored = json.loads(new_text), json.loads(stored_text)
    a, b = _outputs(new), _outputs(stored)
    if len(a) != len(b) or [len(c.get("outputs", [])) for c in new["cells"]] != \
            [len(c.get("outputs", [])) for c in stored["cells"]]:
        return False
    changed = False
    for out_new, out_old in zip(a, b, strict=True):
        data_new, data_old = out_new.get("data", {}), out_old.get("data", {})
        png_new, png_old = data_new.get("image/png"), data_old.get("image/png")
        if png_new is None or png_old is None or png_new == png_old:
            continue
        decode = lambda s: base64.b64decode("".join(s) if isinstance(s, list) else s)  # noqa: E731
        if images_match(decode(png_new), decode(png_old)):
            data_new["image/png"] = png_old
            changed = True
    if not changed:
        return False
    import nbformat  # nbformat only for notebooks

    nbformat.write(nbformat.from_dict(new), str(new_path))
    return new_path.read_text(encoding="utf-8") == stored_text
