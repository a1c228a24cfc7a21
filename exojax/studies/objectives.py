"""Differentiable design objectives: smooth peak muscle activation of a case (for jax.grad)."""
from __future__ import annotations

import jax
import numpy as np

from exojax.exo.hybrid import simulate
from exojax.muscles.recruitment import muscle_recruitment
from exojax.muscles.static_optimization import smooth_max
from exojax.studies.metrics import PAPER_MUSCLES


def activation_objective(study, controller, muscles=("bfsh", "glmax", "recfem"), temperature=0.02,
                         frames=None):
    """f(design) -> smooth max over time and the named muscle groups of the activation.

    frames: slice of the simulated frames that enter the objective (default: the reported cycle).
    Pure in the design, so ``jax.grad(f)`` gives design sensitivities through the whole chain:
    hybrid simulation, controller least squares and static optimization.
    """
    sub, st, inputs, dt = study.subject, study.static, study.inputs, study.dt
    frames = sub.cycle if frames is None else frames
    cols = np.array([sub.human.muscles.index(m) for g in muscles for m in PAPER_MUSCLES[g]])
    stop = frames.stop if frames.stop is not None else len(sub.track.time)
    inputs = jax.tree_util.tree_map(lambda a: a[:stop], inputs)
    start = frames.start or 0

    def f(design):
        out = simulate(design, st, inputs, controller, dt)
        so = muscle_recruitment(sub, out.tau[start:], study.force_velocity, slice(start, stop))
        return smooth_max(so.activation[:, cols].reshape(-1), temperature)
    return f
