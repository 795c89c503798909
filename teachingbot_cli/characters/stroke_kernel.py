""":mod:`~teachingbot_cli.characters.segment`'s stroke search distances compiled (numba): every
skeleton node's distance to a registered stroke and the cost of entering the stroke's path
there, in one pass over the node–waypoint pairs, where ``segment`` makes a matrix of them and
reduces it four ways. Used where numba is loaded already — the study's process, which measures
every simulated writing; ``tb characters extract`` does not load numba and runs ``segment``'s
numpy functions.

The same numbers as ``segment``'s ``_first_half``, ``_node_distances`` and ``_entry_costs``,
bit for bit (tested): each distance is √(Δu² + Δv²) of node − waypoint as there, an entry cost
``ENDPOINT_WEIGHT·d + ALONG_WEIGHT·s`` as there, and a least value is the same whichever order
the values are compared in. ``segment`` calls this only for finite waypoints (a NaN would
have to be propagated as numpy's reductions do).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def stroke_distances(uv, dense, s, half, reach, endpoint_weight, along_weight, whole):
    """For each node (a row of ``uv``): its least distance to the waypoints of ``dense`` on the
    first half (``half[j]``), the least entry cost over those within ``reach`` (∞ if none), and
    — if ``whole`` — its least distance to all of ``dense`` (an empty array otherwise)."""
    n, m = uv.shape[0], dense.shape[0]
    near = np.empty(n)
    cost = np.empty(n)
    node = np.empty(n if whole else 0)
    for i in range(n):
        x, y = uv[i, 0], uv[i, 1]
        best_half = np.inf
        best_cost = np.inf
        best_rest = np.inf  # squared
        for j in range(m):
            dx = x - dense[j, 0]
            dy = y - dense[j, 1]
            dd = dx * dx + dy * dy
            if half[j]:
                d = math.sqrt(dd)
                if d < best_half:
                    best_half = d
                if d <= reach:
                    c = endpoint_weight * d + along_weight * s[j]
                    if c < best_cost:
                        best_cost = c
            elif whole and dd < best_rest:
                best_rest = dd
        near[i] = best_half
        cost[i] = best_cost
        if whole:
            node[i] = min(best_half, math.sqrt(best_rest))
    return near, cost, node
