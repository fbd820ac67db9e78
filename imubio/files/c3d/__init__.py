"""C3D files: the :class:`Trial` record, reading, writing and inspecting.

Modules by role:

- :mod:`imubio.files.c3d.trial` — :class:`Trial`, marker trajectories and analog channels;
- :mod:`imubio.files.c3d.codecs` — the processor formats (Intel, DEC, SGI/MIPS);
- :mod:`imubio.files.c3d.parameters` — the parameter section;
- :mod:`imubio.files.c3d.reader` — :func:`read_c3d`;
- :mod:`imubio.files.c3d.writer` — :func:`write_c3d` (through ``c3d.Writer``);
- :mod:`imubio.files.c3d.inspect` — :func:`inspect_report`.
"""

from imubio.files.c3d.codecs import PROCESSOR_DEC, PROCESSOR_INTEL, PROCESSOR_MIPS
from imubio.files.c3d.inspect import inspect_report
from imubio.files.c3d.reader import read_c3d
from imubio.files.c3d.trial import Trial
from imubio.files.c3d.writer import write_c3d

__all__ = ["Trial", "read_c3d", "write_c3d", "inspect_report",
           "PROCESSOR_INTEL", "PROCESSOR_DEC", "PROCESSOR_MIPS"]
