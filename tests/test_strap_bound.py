"""The strap-force LP bound (exojax.studies.strap_bound): against the exact second-order-cone
optimum, against the strap forces a MAC run attains, and the README's values: on the default
motion no cuff position of the design space carries MAC's share within the comfort limits."""
import copy
import functools
import itertools
import warnings

import numpy as np
import pytest
from scipy.optimize import minimize

from exojax.studies import strap_bound as sb
from conftest import SUBJECT19, needs_shared


def _exact(M, t, lim, start):
    """min s s.t. M f = t, |f_k| <= s lim_k, by SLSQP in g_k = f_k / lim_k and u = s^2: a linear
    objective over the convex set u >= |g_k|^2, smooth, from a feasible start (f, s)."""
    n = M.shape[1]
    scale = np.repeat(lim, 3)
    Ms, ts = M * scale / np.abs(t).max(), t / np.abs(t).max()
    cons = [{"type": "eq", "fun": lambda z: Ms @ z[:n] - ts}]
    cons += [{"type": "ineq", "fun": lambda z, k=k: z[n] - z[3 * k:3 * k + 3] @ z[3 * k:3 * k + 3]}
             for k in range(4)]
    z0 = np.append(start[:n] / scale, start[n] ** 2)
    res = minimize(lambda z: z[n], z0, constraints=cons, method="SLSQP", options={"ftol": 1e-12, "maxiter": 1000})
    assert res.success, res.message
    return np.sqrt(res.x[n])


def _polytope_radius():
    """Farthest vertex of {f: p . f <= 1 for the 26 planes} from the origin (the ball's is 1)."""
    best = 0.0
    for rows in itertools.combinations(sb.PLANES, 3):
        A = np.array(rows)
        if abs(np.linalg.det(A)) > 1e-9:
            v = np.linalg.solve(A, np.ones(3))
            if np.all(sb.PLANES @ v <= 1 + 1e-9):
                best = max(best, np.linalg.norm(v))
    return best


def test_least_peak_brackets_the_exact_optimum():
    """26 planes: within the polytope's radius below the cone optimum; with cutting planes, at it."""
    rng = np.random.default_rng(3)
    rho = _polytope_radius()
    assert 1.0 < rho <= sb.RADIUS
    lim = np.array([600.0, 500.0, 600.0, 500.0])
    for _ in range(5):
        M = rng.normal(size=(6, 12)) * 0.3
        t = rng.normal(size=6) * 100
        lp = sb.least_peak(M, t, lim)
        f0 = np.linalg.lstsq(M, t, rcond=None)[0]
        s0 = max(np.linalg.norm(f0[3 * k:3 * k + 3]) / lim[k] for k in range(4))
        exact = _exact(M, t, lim, np.append(f0, s0))
        assert exact / rho * (1 - 1e-6) <= lp <= exact * (1 + 1e-6), (lp, exact)
        refined = sb.least_peak(M, t, lim, rtol=1e-4)
        assert exact * (1 - 2e-4) <= refined <= exact * (1 + 1e-6), (refined, exact)
    assert sb.least_peak(np.zeros((1, 12)), np.ones(1), lim) == np.inf


@functools.lru_cache(maxsize=None)
def _mac_run(motion):
    from exojax.exo.design import default_design
    from exojax.studies.study import Study, prepare_subject
    design = default_design()
    files = () if motion == "default" else (SUBJECT19 / "IK" / "run400_ik.mot", SUBJECT19 / "ID" / "run400_grf.mot",
                                            None, SUBJECT19 / "Models" / "final.osim")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        study = Study(prepare_subject(*files, design=design), 0.001)
        x, exo = sb.mac_run(study, design)
    return design, study.static, x, exo


def test_bound_below_the_strap_forces_of_a_run():
    """The run's strap forces are one split giving its own strap torques: the bound for those
    torques cannot exceed their peak over the limits, frame by frame."""
    from exojax.studies.constraints import strap_limits
    design, st, x, exo = _mac_run("default")
    M = sb.frame_arms(design, st, x)
    f = np.asarray(exo.strap)
    peak = (np.linalg.norm(f, axis=2) / np.asarray(strap_limits())).max(1)
    frames = range(0, len(M), 5)
    bound = sb.frame_bounds(M, sb.strap_torques(M, f), frames)
    assert np.all(bound <= peak[list(frames)] * (1 + 1e-7))
    assert bound.max() > 0.5 * peak.max()      # and it is not vacuous


# README (Design optimization): the bound at the paper's cuff positions and its least over the
# design space (at the most distal cuffs, the grid's corner)
@pytest.mark.parametrize("motion, paper_bound, least, paper_exact, least_exact", [
    ("default", 1.14, 1.03, 1.230, 1.115), pytest.param("subject19", 0.975, 0.884, 1.036, 0.942, marks=needs_shared)])
def test_mac_share_against_the_comfort_limits(motion, paper_bound, least, paper_exact, least_exact):
    """On the default motion no cuff position carries MAC's share within the comfort limits; on
    subject 19 the paper's cuffs cannot, the distal ones could."""
    design, st, x, exo = _mac_run(motion)
    arms = sb.site_arms(design, st, x)
    M = arms.M
    # M_SH is affine in the two cuff positions: the slopes reproduce a direct evaluation
    d = copy.deepcopy(design)
    d["strap_site"]["femur"] = np.array([0.0, -0.88, 0.0])
    d["strap_site"]["tibia"] = np.array([0.0, -0.35, 0.0])
    direct = sb.frame_arms(d, st, x)
    assert np.abs(direct - arms(-0.88, -0.35)).max() <= 1e-10 * np.abs(direct).max()
    share = sb.mac_share(np.asarray(exo.tau)[:, list(st.hip_knee_rows)], np.asarray(exo.strap), M)
    at_paper = sb.frame_bounds(M, share, range(len(M)))
    assert at_paper.max() == pytest.approx(paper_bound, abs=0.01)
    binding = np.flatnonzero(at_paper > 0.6)
    grid = sb.site_grid(arms, share, binding, [-0.88, -0.59, -0.30])
    assert grid.min() == grid[0, 0]
    assert grid.min() == pytest.approx(least, abs=0.01)
    assert (grid.min() > 1.0) == (motion == "default")
    exact = [sb.peak_bound(Mx, share, range(len(M)), rtol=1e-4) for Mx in (M, arms(-0.88, -0.88))]
    assert exact == pytest.approx([paper_exact, least_exact], abs=0.002)
    assert exact[0] > 1.0 and (exact[1] > 1.0) == (motion == "default")
