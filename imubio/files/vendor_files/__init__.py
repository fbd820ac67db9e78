"""IMU files as vendors' software writes them: Xsens MT Manager, Movella DOT, APDM, Delsys, Shimmer.

``[imu] source = "<vendor>"`` names one of :data:`VENDORS`; :func:`read_vendor` then finds
what that layout holds without a ``[imu.layout]``: the preamble and comment lines, the
delimiter, the row of names (and a row of units under it), the rate in the header, the
clock (a counter that wraps, microseconds since power-on, milliseconds since the epoch, a
time column per signal) and each vendor's units. It returns the accelerometer and gyro in
SI on the file's own clock (:class:`VendorRecording`); :mod:`imubio.chains.clocks` brings that
clock onto the optical one.

What each layout is, and where it was read from, is in ``docs/vendor_files.md``. A file
that does not fit its vendor's layout gets a :class:`~imubio.errors.CSVError` (text) or
:class:`~imubio.errors.TableError` (HDF5) naming the line or dataset and what to write in
the study; a channel the study names that the file lacks is a
:class:`~imubio.errors.LabelError` listing those it has.

Modules by role, their public names re-exported here:

- :mod:`~imubio.files.vendor_files.layouts` — :class:`Vendor`, :data:`VENDORS` (each layout's
  channels, clock and units) and :class:`VendorRecording`;
- :mod:`~imubio.files.vendor_files.reader` — :func:`read_vendor` and :func:`match_vendor`;
- :mod:`~imubio.files.vendor_files.text` — the text exports (Xsens MT, Movella DOT, Delsys, Shimmer);
- :mod:`~imubio.files.vendor_files.apdm` — APDM's HDF5;
- :mod:`~imubio.files.vendor_files.clock` — the clock: ticks, wraps and dropped packets.
"""

from imubio.files.vendor_files.clock import MAX_FILLED_PACKETS, RATE_AGREEMENT
from imubio.files.vendor_files.layouts import VENDORS, Vendor, VendorRecording
from imubio.files.vendor_files.reader import match_vendor, read_vendor

__all__ = ["Vendor", "VENDORS", "VendorRecording", "read_vendor", "match_vendor",
           "MAX_FILLED_PACKETS", "RATE_AGREEMENT"]
