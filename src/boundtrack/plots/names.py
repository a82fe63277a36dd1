"""The names a user gives ``boundtrack plot``: its figures and file formats (no plotting here)."""

#: The figures of one run, in order: one file each (``<stem>_<name>.<format>``).
FIGURES = ("error", "tracking", "torque", "filter")
#: File formats the figures are written in.
FORMATS = ("png", "svg", "pdf")
