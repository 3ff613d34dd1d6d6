"""The names a request takes, in a module that imports nothing: the command line's options list
them at start-up, before any of the library is loaded (``keyposer --help`` stays fast)."""

from __future__ import annotations

#: The key-frame methods, in the order tables list them (``methods.METHODS`` is checked against it).
METHOD_NAMES = ("isodata", "near-optimal", "uniform", "curve", "kmeans", "optimal")

#: The method used when none is named: keyposer's own (the README says why).
DEFAULT_METHOD = "near-optimal"

#: How keys play back: slerp (whole poses) or hermite (curves with tangents).
INTERPOLATIONS = ("slerp", "hermite")

#: What key-frames are chosen to minimise (``objectives/``): the error of every frame (``mean``),
#: or the worst frame's (``worst``).
OBJECTIVE_NAMES = ("mean", "worst")

#: What ``--contacts`` and ``--holds`` take.
CONTACT_MODES = ("ignore", "keep")
