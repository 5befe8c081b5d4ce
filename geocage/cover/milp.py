"""Set-cover solvers on a 0/1 cover matrix (private, for :mod:`geocage.cover.wall`).

Rows are wall samples, columns candidate stations; ``a[i, j]`` is 1 when
station j covers sample i (:func:`geocage.cover.kernels.cover_matrix`). The
exact MILP and the LP relaxation (HiGHS, through scipy.optimize) and the
textbook greedy baseline need only the matrix, not the wall's geometry, so
they live apart from the geometric kernels.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import sparse
from scipy.optimize import Bounds, LinearConstraint, linprog, milp


def solve_milp(
    a: sparse.csr_matrix, *, time_limit_s: float, node_limit: int | None = None
) -> tuple[np.ndarray, bool] | None:
    """Minimum set cover of the rows by columns with HiGHS; (chosen columns, proven optimal).

    ``node_limit`` bounds the branch and bound by work, not by the clock, so
    the answer does not depend on how busy the machine is (the time limit is
    then only a safety net).
    """
    n = a.shape[1]
    if a.shape[0] == 0:
        return np.zeros(0, int), True
    res = milp(
        c=np.ones(n),
        constraints=LinearConstraint(a.astype(float), lb=1.0, ub=np.inf),
        integrality=np.ones(n),
        bounds=Bounds(0, 1),
        options={
            "time_limit": max(time_limit_s, 0.05),
            "presolve": True,
            **({} if node_limit is None else {"node_limit": int(node_limit)}),
        },
    )
    if res.x is None:
        return None
    chosen = np.flatnonzero(res.x > 0.5)
    return chosen, bool(res.status == 0)


def solve_greedy(a: sparse.csr_matrix) -> np.ndarray:
    """Greedy set cover: repeatedly take the column that covers most uncovered rows."""
    a_csc = a.tocsc().astype(np.int32)
    a_csr = a.tocsr().astype(np.int32)
    need = np.ones(a.shape[0], bool)
    gain = np.asarray(a_csc.sum(axis=0)).ravel()
    chosen = []
    while need.any():
        j = int(np.argmax(gain))
        if gain[j] <= 0:
            break
        chosen.append(j)
        rows = a_csc.indices[a_csc.indptr[j] : a_csc.indptr[j + 1]]
        rows = rows[need[rows]]
        need[rows] = False
        gain -= np.bincount(a_csr[rows].indices, minlength=a.shape[1]).astype(gain.dtype)
    return np.asarray(chosen, int)


def lp_cover(a: sparse.csr_matrix) -> tuple[float, np.ndarray]:
    """Value and dual weights (one per row) of the covering LP min 1x s.t. Ax >= 1, x >= 0."""
    if a.shape[0] == 0:
        return 0.0, np.zeros(0)
    ones_r, ones_c = np.ones(a.shape[0]), np.ones(a.shape[1])
    res = linprog(ones_c, A_ub=-a.astype(float), b_ub=-ones_r, bounds=(0, None), method="highs-ipm")
    if res.status != 0:
        return math.inf, np.zeros(a.shape[0])
    return float(res.fun), np.maximum(-np.asarray(res.ineqlin.marginals), 0.0)
