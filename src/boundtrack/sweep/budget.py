"""How much work a sweep is, said before it starts: very large sweeps need a confirmation.

A sweep of more than :data:`MAX_MEMBERS` members, or estimated to take more than
:data:`MAX_HOURS` hours, is refused unless confirmed (``boundtrack sweep --yes``,
``run_sweep(..., yes=True)``). The estimate is measured on this machine: when the sweep holds
more than :data:`MEASURE_ABOVE` seconds of simulated time in all (smaller sweeps are not worth
the measurement), its first members (one batch, at most :data:`MEASURED_MEMBERS`) are simulated
and timed, then the time is scaled to every member and divided among the worker processes.
Members of one batch run faster together than alone, so the estimate errs long. Nothing is
written while measuring.
"""

from __future__ import annotations

import time

from ..errors import InputError
from .evaluate import evaluate_batch
from .spec import Member, MemberFactory, SweepSpec, iter_grid

#: Members above which a sweep needs a confirmation, whatever its estimated time.
MAX_MEMBERS = 1_000_000
#: Estimated hours above which a sweep needs a confirmation.
MAX_HOURS = 1.0
#: Simulated seconds (members x duration) above which the time is measured before starting.
MEASURE_ABOVE = 3600.0
#: Members simulated to measure the time per member.
MEASURED_MEMBERS = 8
#: Local worker processes per core above which a sweep needs a confirmation (each is a Python
#: process of its own, ~150 MB, and more than the cores only share them).
MAX_WORKERS_PER_CORE = 4


def check_workers(workers: int, batches: int, cores: int, yes: bool) -> None:
    """Refuse more local worker processes than MAX_WORKERS_PER_CORE per core (of those the
    batches would use) unless ``yes``: ``--workers 200`` for 20 is a typo more often than not."""
    started = min(workers, batches)
    most = MAX_WORKERS_PER_CORE * max(1, cores)
    if yes or started <= most:
        return
    raise InputError(
        f"--workers {workers} would start {started} worker processes on {cores} "
        f"core{'s' if cores != 1 else ''} (each a Python process of its own, ~150 MB; more than "
        f"the cores only share them): give at most {most} (--workers {cores} uses every core), "
        "or --yes to start them anyway")


def first_members(spec: SweepSpec, factory: MemberFactory, n: int) -> list[Member]:
    """Members 0 .. n-1 of ``spec``, built without building the others."""
    out: list[Member] = []
    for gi, point in iter_grid(spec):
        for k in range(spec.samples):
            if len(out) == n:
                return out
            out.append(factory.member(gi * spec.samples + k, gi, k, point))
    return out


def seconds_per_member(spec: SweepSpec, factory: MemberFactory) -> tuple[float, int]:
    """(wall time per member [s], members timed): the first batch simulated twice, the
    faster run kept (the first may include compiling the kernels)."""
    batch = first_members(spec, factory, min(spec.batch_size, MEASURED_MEMBERS))
    best = float("inf")
    for _ in range(2):
        start = time.perf_counter()
        evaluate_batch(spec, batch)
        best = min(best, time.perf_counter() - start)
    return best / len(batch), len(batch)


def check_size(spec: SweepSpec, factory: MemberFactory, processes: int, yes: bool) -> None:
    """Refuse a very large sweep unless ``yes`` (see the module docstring), with an estimate of
    its time on this machine."""
    size = spec.size
    simulated = size * spec.setup.duration
    if yes or (size <= MAX_MEMBERS and simulated <= MEASURE_ABOVE):
        return
    per_member, timed = seconds_per_member(spec, factory)
    hours = per_member * size / max(1, processes) / 3600.0
    if size <= MAX_MEMBERS and hours <= MAX_HOURS:
        return
    what = f"more than {MAX_MEMBERS:,} members" if size > MAX_MEMBERS else (
        f"more than {MAX_HOURS:g} hour")
    raise InputError(
        f"{spec.path}: {size:,} members ({spec.grid_size:,} grid "
        f"point{'s' if spec.grid_size != 1 else ''} x [sweep] samples = "
        f"{spec.samples:,}) x {spec.setup.duration:g} s would take ~{hours:.3g} hours on this "
        f"machine with {processes} worker process{'es' if processes != 1 else ''} (measured: "
        f"{timed} members in {per_member * timed:.2g} s); a sweep of {what} runs only when "
        "confirmed: give --yes, or lower [sweep] samples or the [grid] lists"
    )
