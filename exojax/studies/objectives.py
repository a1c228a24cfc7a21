"""Differentiable design objectives over a gait cycle: muscle activation peaks or recruitment
effort, plus the reserve torque recruitment could not cover, plus device-limit penalties.

A muscle pinned at a = 1 has no activation gradient; the torque it cannot supply shows up as
the recruitment residual C (reserve torque). Both objectives therefore contain C:

* ``peak``: mean over the chosen muscles of their smooth (log-sum-exp) peak over the cycle,
  plus ``reserve_weight`` x the cycle mean of |C|^2 (Nm^2).
* ``effort``: the recruitment cost sum a^2 + w C^T C integrated over the cycle (s).

The true, unsmoothed per-muscle peaks are returned beside the value.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from exojax.errors import InputError
from exojax.exo.hybrid import simulate
from exojax.muscles.static_optimization import smooth_max
from exojax.studies import constraints
from exojax.studies.metrics import PAPER_MUSCLES

OBJECTIVES = ("peak", "effort")
REPORTED = tuple(PAPER_MUSCLES)      # the paper's six muscles (left leg)
TEMPERATURE = 0.01                   # activation smooth-max temperature
RESERVE_WEIGHT = 1e-4                # per Nm^2 of mean squared reserve torque


def muscle_columns(human, muscles):
    """Name -> MyoLeg columns: a paper muscle group (glmax: its three parts) or a MyoLeg muscle."""
    out = {}
    for m in muscles:
        if m in PAPER_MUSCLES:
            out[m] = [human.muscles.index(n) for n in PAPER_MUSCLES[m]]
        elif m in human.muscles:
            out[m] = [human.muscles.index(m)]
        else:
            raise InputError("--muscles", f"unknown muscle '{m}' (a paper group {', '.join(PAPER_MUSCLES)} "
                             "or a MyoLeg muscle name)")
    if not out:
        raise InputError("--muscles", "no muscle chosen")
    return out


def design_objective(study, controller, kind="peak", muscles=REPORTED, limits=None, frames=None,
                     temperature=TEMPERATURE, reserve_weight=RESERVE_WEIGHT, method="static",
                     tendon="compliant"):
    """f(design, reference=None, limits=None) -> (value, aux), pure in the design
    (``jax.value_and_grad(f, has_aux=True)``).

    limits: constraints.Limits, device limits applied as penalties (default: ``limits`` given
    here; jit arguments, so changing them does not recompile); reference: (m,) smooth peaks of
    the start design that the muscle-rise limit is measured from (None or inf: no rise limit).
    frames: track frames of the objective (default the reported cycle); the simulation runs
    from the first frame to frames.stop. method, tendon: muscle_recruitment's. aux: true
    peaks (m,), smooth peaks, reserve, effort, peak forces and strap displacements, penalty,
    objective (without penalty).
    """
    if kind not in OBJECTIVES:
        raise InputError("--objective", f"unknown objective '{kind}' (choose from {', '.join(OBJECTIVES)})")
    sub, st, dt = study.subject, study.static, study.dt
    frames = sub.cycle if frames is None else frames
    stop = frames.stop if frames.stop is not None else len(sub.track.time)
    start = frames.start or 0
    inputs = jax.tree_util.tree_map(lambda a: a[:stop], study.inputs)
    cols = muscle_columns(sub.human, muscles)
    default_limits = constraints.Limits() if limits is None else limits

    def f(design, reference=None, limits=None):
        limits = constraints.as_numbers(default_limits if limits is None else limits)
        out = simulate(design, st, inputs, controller, dt)
        cyc = jax.tree_util.tree_map(lambda x: x[start:], out)
        so = study.recruit(cyc.tau, cyc.grf_force, cyc, slice(start, stop), method, tendon=tendon)
        a = so.activation
        groups = jnp.stack([a[:, c].max(axis=1) for c in cols.values()])          # (m, T)
        true_peak = groups.max(axis=1)
        smooth = jnp.stack([smooth_max(a[:, c].reshape(-1), temperature) for c in cols.values()])
        reserve = jnp.mean(jnp.sum(so.residual ** 2, axis=1))
        effort = jnp.sum(so.cost) * dt
        value = smooth.mean() + reserve_weight * reserve if kind == "peak" else effort
        penalty = constraints.penalty(cyc, limits, smooth, reference)
        strap, actuator = constraints.peak_forces(cyc)
        aux = {"true_peak": true_peak, "smooth_peak": smooth, "reserve": reserve, "effort": effort,
               "objective": value, "penalty": penalty, "peak_strap": strap, "peak_actuator": actuator,
               "peak_displacement": constraints.peak_displacements(cyc)}
        return value + penalty, aux
    return f

