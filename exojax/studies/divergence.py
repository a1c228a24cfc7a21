"""Blow-up detection right after a simulation: the first non-finite or runaway value, named.

A case whose outputs go non-finite, or whose exo leaves the human it is strapped to, has no
meaningful result; the error names the case, the source held responsible, the first bad step,
its time and the quantity, instead of letting NaN reach the reports.
"""
from __future__ import annotations

import jax
import numpy as np

from exojax.errors import InputError

MAX_EXO_LAG = 1.0   # rad between an exo joint and the human joint it follows (MAC, default cycle: 0.25)


class SimulationError(RuntimeError):
    """A simulation blew up with inputs that are not to blame (the paper design): a bug."""


def _first_bad(name, a, limit=None):
    a = np.asarray(a)
    bad = ~np.isfinite(a) if limit is None else ~(np.abs(a) <= limit)
    if not bad.any():
        return None
    k = int(np.argmax(bad.reshape(len(a), -1).any(axis=1)))
    return k, name, a[k].reshape(-1)[np.argmax(bad[k].reshape(-1))]


def first_divergence(fields, lag=None):
    """(step, name, value) of the first non-finite value of any (T, ...) array in ``fields``
    (name -> array) or exo lag (T, 6) beyond MAX_EXO_LAG; None if there is none."""
    hits = [h for h in (_first_bad(n, a) for n, a in fields.items()) if h is not None]
    if lag is not None:
        h = _first_bad("exo joint lag behind the human (rad)", lag, MAX_EXO_LAG)
        hits += [h] if h is not None else []
    return min(hits, key=lambda h: h[0]) if hits else None


def check_simulation(case, time, fields, source=None, lag=None):
    """Raise if ``first_divergence(fields, lag)`` finds one. ``source``: the input held
    responsible (an InputError naming it), or None (the paper's inputs: a SimulationError,
    reported as an internal error)."""
    if any(isinstance(a, jax.core.Tracer) for a in jax.tree_util.tree_leaves((fields, lag))):
        return      # inside jit / vmap / grad: nothing concrete to check
    hit = first_divergence(fields, lag)
    if hit is None:
        return
    k, name, value = hit
    problem = (f"case {case}: simulation diverged at step {k} (t = {time[k]:.4f} s): "
               f"{name} is {value:.4g}")
    if source is None:
        raise SimulationError(problem)
    raise InputError(source, problem)
