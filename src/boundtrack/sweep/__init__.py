"""Gain and robustness sweeps: many members of one setting, scored, on local processes or Dask.

A sweep file (TOML, :mod:`boundtrack.sweep.spec`) fixes a setting and varies gains, initial
errors, model errors, payload, encoder effects and the control rate over a grid and/or random
draws. :func:`run_sweep` simulates every member (:mod:`boundtrack.sweep.evaluate`), writes the
rows batch by batch so an interrupted sweep resumes (:mod:`boundtrack.sweep.store`), and reports
(:mod:`boundtrack.sweep.report`). The command line is ``boundtrack sweep SWEEP.toml``.
Needs the ``sweep`` extra (pandas, pyarrow, dask[distributed]).
"""

from .evaluate import evaluate_batch, evaluate_member, member_factory, simulate_member
from .perturb import Encoder, perturbed_robot
from .result import SweepResult
from .runner import run_sweep
from .spec import PARAMETERS, Member, SweepSpec, load_sweep, parse_sweep

__all__ = [
    "PARAMETERS",
    "Encoder",
    "Member",
    "SweepResult",
    "SweepSpec",
    "evaluate_batch",
    "evaluate_member",
    "load_sweep",
    "member_factory",
    "parse_sweep",
    "perturbed_robot",
    "run_sweep",
    "simulate_member",
]
