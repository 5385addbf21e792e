"""The economic OCP (`control/ocp.py`) in the stage-wise order of a structure-exploiting
solver (fatrop: a Riccati recursion over the stages).

Such a solver wants the variables as x_0, u_0, x_1, u_1, ..., x_N and the constraints stage by
stage: the gap-closing rows x_{k+1} - F(x_k, u_k) = 0 (coefficient exactly +1 on x_{k+1}),
then the stage's own rows, which may depend on x_k and u_k only. `EconomicOCP` orders its
vector by kind (all inputs, all lifted states, all slacks) and rate-limits each input against
the one before, which couples two stages. Here:

    stage 0:      x_0 = ()                      u_0 = (w(k), s(k))
    stage j >= 1: x_j = (z(k+j), w(k+j-1))      u_j = (w(k+j), s(k+j))     (j < N)
    stage N:      x_N = (z(k+N), w(k+N-1))      u_N = ()

The previous input rides along as a state (x_{j+1}'s w part = w(k+j)), so the rate row of
stage j, w(k+j) - w(k+j-1), depends on its own stage; z(k) is the parameter z0 (SPEC §3: the
first state is measured), so stage 0 has no state. The objective and the soft-bound rows are
the OCP's own, evaluated at the reordered vector; the gap rows are built here from the
model's transition so that their coefficient on x_{k+1} is exactly one (fatrop checks).
Only a model whose stage needs nothing but the stage before fits: the van Henten model by
multiple shooting, not a network's window of W past steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.control.ocp import EconomicOCP, NS
from greenhouse_ros.errors import ConfigError


@dataclass(frozen=True)
class StageStructure:
    """The stage dimensions, as fatrop's 'manual' structure takes them (each of length N+1)."""

    horizon: int
    nx: list[int]
    nu: list[int]
    ng: list[int]


class StageWiseProblem:
    """One EconomicOCP reordered stage-wise: the NLP, its structure, and the maps of the
    solver's arguments and solutions between the OCP's order and the stage-wise one."""

    def __init__(self, ocp: EconomicOCP):
        c = ocp.config
        if c.shooting != 'multiple' or ocp.lift_outputs:
            raise ConfigError(
                'a stage-wise solver needs a model whose state is its own (multiple '
                f'shooting of the van Henten model); got model {ocp.prediction.name!r} with '
                f"shooting={c.shooting!r}: a network's window spans {c.horizon} stages")
        if c.move_weight:
            raise ConfigError(f'move_weight={c.move_weight!r}: a stage-wise solver needs 0 '
                              '(the move penalty couples the inputs of two stages)')
        n, nz = c.horizon, ocp.blocks['z'][1]
        o_w, o_z, o_s = (ocp.blocks[key][0] for key in ('w', 'z', 's'))
        # For each stage-wise entry: its index in the OCP's x, or -1 for a previous input.
        source: list[int] = []
        previous: list[int] = []   # positions of the previous-input states
        for j in range(n + 1):
            if j:
                source += range(o_z + nz * (j - 1), o_z + nz * j)
                previous += range(len(source), len(source) + 3)
                source += [-1] * 3
            if j < n:
                source += range(o_w + 3 * j, o_w + 3 * (j + 1))
                source += range(o_s + NS * j, o_s + NS * (j + 1))
        self._source = np.array(source)
        self._kept = np.flatnonzero(self._source >= 0)
        self._position = np.empty(ocp.x.numel(), dtype=int)   # OCP index -> stage-wise
        self._position[self._source[self._kept]] = self._kept
        self._previous = np.array(previous)   # stage j+1's previous input = w(k+j)
        self._previous_source = self._position[o_w + np.arange(3 * n)]
        self.structure = StageStructure(n, [0] + [nz + 3] * n, [3 + NS] * n + [0],
                                        [3 + NS] * n + [0])
        self._build(ocp, n, nz, o_w, o_z)

    def _build(self, ocp: EconomicOCP, n: int, nz: int, o_w: int, o_z: int) -> None:
        sym: Any = ca.SX if ocp.config.expand else ca.MX
        x: Any = sym.sym('x', self._source.size)
        p: Any = sym.sym('p', ocp.p.numel())
        old = ca.Function('ocp_fg', [ocp.x, ocp.p], [ocp.f, ocp.g])
        if ocp.config.expand:
            old = old.expand()
        f, g_old = old(x[self._position.tolist()], p)
        z_scale = ca.DM(ocp.lifted_scale)
        nz0 = ocp.z_scale.size
        g_m, g_s = ocp.g_blocks['moves'][0], ocp.g_blocks['soft'][0]
        rows: list[Any] = []
        # The OCP's constraint row of each stage-wise row, with its sign (0: a new row).
        row_source: list[int] = []
        row_sign: list[float] = []
        for j in range(n):
            w_j = x[self._position[o_w + 3 * j + np.arange(3)].tolist()]
            z_j = (p[:nz0] if j == 0 else
                   z_scale * x[self._position[o_z + nz * (j - 1) + np.arange(nz)].tolist()])
            d_j = p[nz0 + 4 * j:nz0 + 4 * (j + 1)]
            z_next, _ = ocp.prediction.transition(z_j, ca.DM(ocp.u_max) * w_j, d_j)
            state_next = self._stage_offset(j + 1)   # where x_{j+1} starts
            rows.append(x[state_next:state_next + nz] - z_next / z_scale)
            rows.append(x[state_next + nz:state_next + nz + 3] - w_j)
            row_source += [ocp.g_blocks['defects'][0] + nz * j + i for i in range(nz)]
            row_sign += [-1.0] * nz
            row_source += [-1] * 3
            row_sign += [0.0] * 3
            if j == 0:
                rows.append(w_j)   # the bounds carry the applied input (ocp.arguments)
            else:
                rows.append(w_j - x[self._stage_offset(j) + nz:self._stage_offset(j) + nz + 3])
            rows.append(g_old[g_s + NS * j:g_s + NS * (j + 1)])
            row_source += list(range(g_m + 3 * j, g_m + 3 * (j + 1)))
            row_source += list(range(g_s + NS * j, g_s + NS * (j + 1)))
            row_sign += [1.0] * (3 + NS)
        self._row_source, self._row_sign = np.array(row_source), np.array(row_sign)
        self._ocp_rows = ocp.g.numel()
        self.nlp = {'x': x, 'p': p, 'f': f, 'g': ca.vertcat(*rows)}

    def _stage_offset(self, j: int) -> int:
        """Index of stage j's first entry (its state, then its controls)."""
        s = self.structure
        return int(sum(s.nx[:j]) + sum(s.nu[:j]))

    # ---- the maps between the two orders ----
    def arguments(self, arguments: dict[str, Any]) -> dict[str, NDArray[np.float64]]:
        """A solver's arguments in the OCP's order (ocp.arguments) -> stage-wise."""
        size = self._source.size
        x0, lbx, ubx = np.zeros(size), np.full(size, -np.inf), np.full(size, np.inf)
        source = self._source[self._kept]
        x0[self._kept] = np.asarray(arguments['x0'], float).ravel()[source]
        lbx[self._kept] = np.asarray(arguments['lbx'], float)[source]
        ubx[self._kept] = np.asarray(arguments['ubx'], float)[source]
        x0[self._previous] = x0[self._previous_source]
        lbg_old, ubg_old = (np.asarray(arguments[key], float) for key in ('lbg', 'ubg'))
        mapped = self._row_source >= 0   # the rest (w(k+j) carried) are equalities to 0
        rows = self._row_source[mapped]
        lbg, ubg = np.zeros(self._row_source.size), np.zeros(self._row_source.size)
        sign = self._row_sign[mapped]
        low, high = lbg_old[rows], ubg_old[rows]
        lbg[mapped] = np.where(sign > 0, low, -high)
        ubg[mapped] = np.where(sign > 0, high, -low)
        return {'x0': x0, 'p': np.asarray(arguments['p'], float), 'lbx': lbx, 'ubx': ubx,
                'lbg': lbg, 'ubg': ubg}

    def solution(self, solution: dict[str, Any]) -> dict[str, Any]:
        """A stage-wise solution -> the OCP's order (x, lam_x, lam_g, f); the multipliers
        of the previous-input states and their gap rows have no place there and are
        dropped."""
        x, lam_x = (np.asarray(solution[key], float).ravel() for key in ('x', 'lam_x'))
        lam_g_new = np.asarray(solution['lam_g'], float).ravel()
        lam_g = np.zeros(self._ocp_rows)
        mapped = self._row_source >= 0
        lam_g[self._row_source[mapped]] = self._row_sign[mapped] * lam_g_new[mapped]
        return {'x': x[self._position], 'lam_x': lam_x[self._position], 'lam_g': lam_g,
                'f': solution['f']}
