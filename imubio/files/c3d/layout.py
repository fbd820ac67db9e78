"""The layout of a C3D frame: points, storage, rates and analog samples per frame, and how many
frames the data section holds. Where the header and the parameters disagree, the layout the
file's size supports is taken, and the file refused when neither fits (a wrong frame stride
would return plausible-looking garbage).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from imubio.files.c3d.header import Header, c3d_failure
from imubio.files.c3d.parameters import Params


@dataclass
class FrameLayout:
    """What one frame of the data section holds."""

    n_points: int
    is_float: bool
    scale: float
    point_rate: float
    n_analog: int
    apf: int
    analog_words: int
    analog_rate: float

    @property
    def word(self) -> int:
        return 4 if self.is_float else 2

    @property
    def words_per_frame(self) -> int:
        return 4 * self.n_points + self.analog_words


def frame_layout(params: Params, head: Header, claims: list[int], avail_bytes: int,
            notes: list[str], path: Path) -> FrameLayout:
    """Points, storage, rates and analog samples per frame, from header and parameters."""
    p_used = params.ints("POINT:USED", unsigned=True)
    n_points = int(p_used[0]) if p_used is not None and p_used.size else head.point_count
    if p_used is not None and p_used.size and n_points != head.point_count:
        notes.append(f"header says {head.point_count} points, POINT:USED {n_points}; POINT:USED is used")

    scale = params.number("POINT:SCALE")
    if scale is None or scale == 0:
        scale = head.scale
    if not math.isfinite(scale):
        raise c3d_failure(path, f"POINT:SCALE is {scale}; expected a finite number (negative = float storage)")
    is_float = scale < 0
    if not is_float and scale == 0 and n_points > 0:
        raise c3d_failure(path, "POINT:SCALE and the header scale are both 0: integer coordinates "
                          "cannot be scaled")

    point_rate = params.number("POINT:RATE")
    if point_rate is None or point_rate <= 0:
        point_rate = head.rate
    if not (math.isfinite(point_rate) and point_rate > 0):
        raise c3d_failure(path, f"point rate is {point_rate} Hz (POINT:RATE and header); expected a "
                          "positive rate")
    layout = FrameLayout(n_points=n_points, is_float=is_float, scale=scale, point_rate=point_rate,
                     n_analog=0, apf=0, analog_words=0, analog_rate=0.0)
    _analog_layout(layout, params, head, claims, avail_bytes, notes, path)
    return layout


def _fits(frame_bytes: int, claims: list[int], avail_bytes: int) -> bool:
    """Whether some claimed frame count fills the data section with frames of this
    size, to within the padding of its last 512-byte block."""
    return any(0 <= avail_bytes - c * frame_bytes < 512 for c in claims if c > 0)


def _analog_layout(layout: FrameLayout, params: Params, head: Header, claims: list[int],
                   avail_bytes: int, notes: list[str], path: Path) -> None:
    """Fill in the analog channels, samples per frame and analog rate of ``layout``.

    Two sources give the samples per frame: ANALOG:RATE / POINT:RATE, and the
    header's analog words per frame / ANALOG:USED. When they disagree, the one
    whose frame size the data section's length supports is taken.
    """
    point_rate = layout.point_rate
    a_used = params.ints("ANALOG:USED", unsigned=True)
    if a_used is not None and a_used.size:
        n_analog = int(a_used[0])
    else:
        n_analog = head.analog_count // head.apf if head.apf else 0
    a_rate_param = params.number("ANALOG:RATE")
    apf_rate = None
    if a_rate_param is not None and a_rate_param > 0:
        ratio = a_rate_param / point_rate
        if abs(ratio - round(ratio)) < 1e-3 * max(1.0, ratio) and round(ratio) >= 1:
            apf_rate = int(round(ratio))

    if n_analog == 0:
        apf = apf_rate or head.apf
        if head.analog_count:
            notes.append(f"header has {head.analog_count} analog words per frame but ANALOG:USED "
                         "is 0; they are skipped")
        layout.apf, layout.analog_words = apf, head.analog_count
        layout.analog_rate = float(a_rate_param) if a_rate_param else float(apf * point_rate)
        return

    apf_head = head.analog_count // n_analog if head.analog_count % n_analog == 0 else None
    if apf_head == 0:
        apf_head = None
    rate_text = f"ANALOG:RATE {a_rate_param:g} Hz / POINT:RATE {point_rate:g} Hz" \
        if a_rate_param is not None else "ANALOG:RATE (absent)"
    head_text = f"the header's {head.analog_count} analog words per frame / ANALOG:USED {n_analog}"
    if apf_rate is None and apf_head is None:
        raise c3d_failure(
            path,
            f"{head.analog_count} analog words per frame do not divide into ANALOG:USED = {n_analog} "
            f"channels and ANALOG:RATE ({a_rate_param}) is not an integer multiple of "
            f"POINT:RATE ({point_rate:g} Hz); the analog layout cannot be recovered",
        )
    if apf_rate is None:
        apf = apf_head
        notes.append(
            f"ANALOG:RATE ({a_rate_param} Hz) is not {apf} x POINT:RATE ({point_rate:g} Hz) "
            f"as the header's {head.analog_count} analog words per frame imply; "
            f"analog rate taken as {apf * point_rate:g} Hz"
        )
    elif apf_head is None or apf_head == apf_rate:
        apf = apf_rate
        if head.analog_count != n_analog * apf:
            notes.append(
                f"header says {head.analog_count} analog words per frame, which is not a multiple "
                f"of ANALOG:USED = {n_analog}; using ANALOG:RATE/POINT:RATE = {apf} samples per frame"
            )
    else:
        apf = _choose_by_size(layout, n_analog, apf_rate, apf_head, rate_text, head_text,
                              claims, avail_bytes, notes, path)
    layout.n_analog, layout.apf, layout.analog_words = n_analog, apf, n_analog * apf
    layout.analog_rate = apf * point_rate


def _choose_by_size(layout: FrameLayout, n_analog: int, apf_rate: int, apf_head: int, rate_text: str,
                    head_text: str, claims: list[int], avail_bytes: int, notes: list[str],
                    path: Path) -> int:
    """Samples per frame when parameters say ``apf_rate`` and the header ``apf_head``."""
    bytes_of = {apf: (4 * layout.n_points + n_analog * apf) * layout.word
                for apf in (apf_rate, apf_head)}
    fit = {apf: _fits(fb, claims, avail_bytes) for apf, fb in bytes_of.items()}
    exact = [apf for apf in (apf_rate, apf_head) if fit[apf]]
    frames = max(claims) if claims else 0
    sizes = (f"{frames} frames x {bytes_of[apf_rate]} bytes = {frames * bytes_of[apf_rate]}, "
             f"or x {bytes_of[apf_head]} bytes = {frames * bytes_of[apf_head]}")
    if len(exact) == 1:
        apf = exact[0]
        source = rate_text if apf == apf_rate else head_text
        other = apf_head if apf == apf_rate else apf_rate
        notes.append(
            f"analog samples per frame: {rate_text} gives {apf_rate}, {head_text} gives "
            f"{apf_head}; the data section ({avail_bytes} bytes) holds the layout of {source}, "
            f"so {apf} samples per frame are read, not {other}"
        )
        return apf
    # a shorter layout "fitting" a truncated or padded file is no evidence: only exact fits count
    why = "fit both" if len(exact) == 2 else "fit neither"
    raise c3d_failure(
        path,
        f"analog samples per frame are ambiguous: {rate_text} gives {apf_rate}, {head_text} gives "
        f"{apf_head}, and the data section's {avail_bytes} bytes {why} ({sizes}); the file cannot "
        "be read without guessing the frame stride — re-export it, or repair the header's analog "
        "words per frame or ANALOG:RATE",
    )


def frame_count(layout: FrameLayout, claims: list[int], avail_bytes: int, notes: list[str],
                 path: Path) -> tuple[int, int]:
    """(frames to read, frames claimed): the largest claim the data section holds."""
    frame_bytes = layout.words_per_frame * layout.word
    if frame_bytes == 0:
        n_frames = max(claims) if claims else 0
        avail = n_frames
    else:
        avail = avail_bytes // frame_bytes
        fitting = [c for c in claims if c <= avail]
        n_frames = max(fitting) if fitting else avail
    claimed = max(claims) if claims else n_frames
    if claimed > n_frames:
        if n_frames == 0:
            raise c3d_failure(path, f"header claims {claimed} frames but the data section holds no "
                              f"complete frame ({avail_bytes} bytes, {frame_bytes} per frame)")
        notes.append(f"header/parameters claim {claimed} frames but the data section holds "
                     f"{n_frames}; the {n_frames} stored frames are read")
    return n_frames, claimed
