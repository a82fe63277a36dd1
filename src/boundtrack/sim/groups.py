"""Pinocchio's batched RNEA and ABA over members grouped by the model they share."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from ..model.robot import Robot

#: A group of members sharing a model is split over threads only from this many members per
#: thread: below it the threads' start-up and barrier cost more than they save (and on a busy
#: machine a descheduled thread stalls the whole call).
MIN_MEMBERS_PER_THREAD = 128


class ModelGroups:
    """Contiguous runs of members sharing one Pinocchio model, each with its ModelPool.

    Pinocchio's batched calls take one model for the whole call, so a batch of B members makes
    one call per run of members whose robots share a ``model`` object (members are sorted so that
    they are contiguous, see :func:`boundtrack.sim.batch.simulate_batch`).
    """

    def __init__(self, robots: Sequence[Robot], num_threads: int = 1) -> None:
        self.segments: list[tuple[int, int, int, pin.ModelPool]] = []
        pools: dict[int, pin.ModelPool] = {}
        start = 0
        for i in range(1, len(robots) + 1):
            if i == len(robots) or robots[i].model is not robots[start].model:
                model = robots[start].model
                pool = pools.get(id(model))
                if pool is None:
                    pool = pools[id(model)] = pin.ModelPool(model, num_threads)
                threads = max(1, min(num_threads, (i - start) // MIN_MEMBERS_PER_THREAD))
                self.segments.append((start, i, threads, pool))
                start = i

    def rnea(self, q: np.ndarray, v: np.ndarray, a: np.ndarray, out: np.ndarray) -> None:
        """out[i] = rnea(q[i], v[i], a[i]) for every member (arrays (B, nq) / (B, nv))."""
        for s, e, nt, pool in self.segments:
            pin.rneaInParallel(nt, pool, q[s:e].T, v[s:e].T, a[s:e].T, out[s:e].T)

    def aba(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, out: np.ndarray) -> None:
        """out[i] = aba(q[i], v[i], tau[i]) (Pinocchio's WORLD convention) for every member."""
        for s, e, nt, pool in self.segments:
            pin.abaInParallel(nt, pool, q[s:e].T, v[s:e].T, tau[s:e].T, out[s:e].T)
