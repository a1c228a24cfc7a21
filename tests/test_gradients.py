"""Design gradients through hybrid simulation, MAC controller and static optimization (float64)."""
import copy
import warnings

import jax
import numpy as np
import pytest

FRAMES = slice(40, 140)   # a short horizon: 140 simulated steps, 100 in the objective


@pytest.fixture(scope="module")
def objective():
    from exojax.exo.design import default_design
    from exojax.studies.objectives import activation_objective
    from exojax.human.subject import prepare
    from exojax.studies.study import Study
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        subject = prepare(dt=0.001)
    f = activation_objective(Study(subject, 0.001), "mac", frames=FRAMES)
    design = default_design()
    value, grad = jax.jit(jax.value_and_grad(f))(design)
    return jax.jit(f), design, value, grad


def _perturbed(design, path, index, h):
    d = copy.deepcopy(design)
    node = d
    for key in path[:-1]:
        node = node[key]
    arr = np.array(node[path[-1]], dtype=float)
    if index is None:
        arr = arr + h
    else:
        arr[index] += h
    node[path[-1]] = arr
    return d


@pytest.mark.parametrize("path,index,h", [
    (("strap", "femur", "k"), 0, 50.0),            # femur strap fore-aft stiffness, N/m
    (("geometry", "femur_length"), None, 1e-5),    # exo femur length change, m
])
def test_mac_activation_gradient_matches_central_differences(objective, path, index, h):
    fj, design, value, grad = objective
    g = np.asarray(grad[path[0]][path[1]] if len(path) == 2 else grad[path[0]][path[1]][path[2]])
    g = float(g if index is None else g[index])
    fd = (float(fj(_perturbed(design, path, index, h))) - float(fj(_perturbed(design, path, index, -h)))) / (2 * h)
    assert np.isfinite(value) and np.isfinite(g)
    assert abs(fd) > 0
    assert g == pytest.approx(fd, rel=1e-3)
