"""A controller with backups: when its decision fails, the next one in line decides.

The neural MPC runs behind this with the van Henten MPC and the thermostat as backups (SPEC §5
robustness): a solve that fails, returns non-finite values or exceeds its time budget is
replaced by the van Henten MPC's decision, and if that fails as well, by the safe rule. The
backups see only the steps they are asked about, so they cost nothing while the primary works.
"""

from __future__ import annotations

from dataclasses import replace
import time
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.control.base import Controller, ControlStatus, Measurement


class FallbackChain:
    """`primary`, then each of `backups` (by `fallback_names`) until one decides."""

    def __init__(self, primary: Controller, backups: Sequence[Controller],
                 fallback_names: Sequence[str]):
        if len(backups) != len(fallback_names):
            raise ValueError(f'fallback_names={list(fallback_names)!r}: one per backup '
                             f'({len(backups)})')
        self.primary = primary
        self.backups = list(zip(fallback_names, backups))
        self.name = primary.name

    def reset(self) -> None:
        for controller in (self.primary, *(b for _, b in self.backups)):
            reset = getattr(controller, 'reset', None)
            if reset is not None:
                reset()

    def act(self, measurement: Measurement,
            forecast: NDArray[np.float64]) -> tuple[NDArray[np.float64], ControlStatus]:
        t0 = time.perf_counter()
        u, status = self.primary.act(measurement, forecast)
        if status.ok:
            return u, status
        for fallback, backup in self.backups:
            u_backup, backup_status = backup.act(measurement, forecast)
            if backup_status.ok and np.all(np.isfinite(u_backup)):
                return u_backup, replace(status, solve_time_s=time.perf_counter() - t0,
                                         fallback=fallback)
        # Every backup failed: the primary's own fallback (its previous plan, or holding).
        return u, replace(status, solve_time_s=time.perf_counter() - t0)
