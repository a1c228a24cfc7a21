"""Gradient of the optimizer's full objective (simulation, MAC, recruitment, reserve torque,
device-limit penalties) through the design space's smooth bounds, against central finite
differences in float64, per parameter family, with the penalties inactive, all active, and the
strap-displacement limit alone."""
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

FRAMES = slice(40, 140)   # a short horizon: 140 simulated steps, 100 in the objective
H = 1e-5                  # central-difference step in the unconstrained variables
WORST = {}


@pytest.fixture(scope="module")
def problem():
    from exojax.exo.design import default_design
    from exojax.human.subject import prepare
    from exojax.studies.constraints import Limits, as_numbers
    from exojax.studies.design_space import DesignSpace
    from exojax.studies.objectives import design_objective
    from exojax.studies.study import Study
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        subject = prepare(dt=0.001)
    space = DesignSpace.load(None)
    base = default_design()
    z0 = jnp.asarray(space.from_design(base))
    f = design_objective(Study(subject, 0.001), "mac", frames=FRAMES)

    def loss(z, ref, limits):
        return f(space.to_design(z, base), ref, limits)
    vg = jax.jit(jax.value_and_grad(loss, has_aux=True))
    fj = jax.jit(lambda z, ref, limits: loss(z, ref, limits)[0])
    off = as_numbers(Limits(None, None, None, None))     # every limit off (inf)
    no_ref = np.full(6, np.inf)     # numpy, as in the tests (jnp.full is weakly typed: a second compile)
    (_, aux), _ = vg(z0, no_ref, off)
    aux = jax.tree_util.tree_map(np.asarray, aux)
    # active: every limit below the start design's peaks, every muscle above its reference
    on = Limits(0.8 * float(aux["peak_strap"][[0, 2]].max()), 0.8 * float(aux["peak_strap"][[1, 3]].max()),
                0.8 * float(aux["peak_actuator"].max()), 0.01, 0.8 * float(aux["peak_displacement"].max()))
    ref = np.asarray(aux["smooth_peak"]) - 0.03
    slide = off._replace(displacement=on.displacement)    # the strap-displacement limit alone
    return space, z0, vg, fj, {"inactive": (no_ref, off), "active": (ref, on), "displacement": (no_ref, slide)}


@pytest.mark.parametrize("penalties", ["inactive", "active", "displacement"])
@pytest.mark.parametrize("family", ["strap_stiffness", "strap_damping", "strap_sites", "femur_length",
                                    "lateral_offsets", "actuator_sites"])
def test_objective_gradient_matches_central_differences(problem, family, penalties):
    space, z0, vg, fj, cases = problem
    ref, limits = cases[penalties]
    (value, aux), g = vg(z0, ref, limits)
    assert (float(aux["penalty"]) > 0) == (penalties != "inactive")
    sl = space.family_slices()[family]
    # every component of the family on its own, and one random direction in it
    dirs = list(np.eye(space.size)[sl]) + [np.zeros(space.size)]
    dirs[-1][sl] = np.random.default_rng(0).normal(size=sl.stop - sl.start)
    errs = []
    for v in dirs:
        v = jnp.asarray(v / np.linalg.norm(v))
        fd = (float(fj(z0 + H * v, ref, limits)) - float(fj(z0 - H * v, ref, limits))) / (2 * H)
        ad = float(g @ v)
        errs.append(abs(ad - fd) / max(abs(fd), 1e-3 * float(jnp.linalg.norm(g))))
    WORST[(family, penalties)] = max(errs)
    print(f"\n{family} ({penalties}): worst relative error {max(errs):.2e} over {len(dirs)} directions")
    assert np.isfinite(float(value))
    assert max(errs) <= 1e-4
