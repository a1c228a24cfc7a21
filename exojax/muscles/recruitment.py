"""Muscle recruitment of a subject's joint torques (the moving leg coordinates, all 80 muscles).

Two methods (``method``):

* ``static``: the paper's static optimization, frame by frame, rigid tendons
  (exojax.muscles.static_optimization), unchanged; the two legs solved as independent groups
  (the cost separates, so the optimum is the whole problem's, at half the time).
* ``dynamic``: one convex QP over the whole cycle with first-order activation dynamics
  (tau_act 15 ms, tau_deact 60 ms; nodes every ``mesh`` s, exojax.muscles.dynamic_optimization),
  the two legs solved as independent groups (vmapped), and compliant tendons for the long-tendon
  muscles (``tendon='compliant'``): a first solve with the isometric capacity F0 FL gives the
  tendon force history, from which the fibre length and velocity follow (exojax.muscles.tendon);
  the second solve uses that compliant-tendon F0 FL FV capacity. (A fixed-point iteration of
  the two steps does not converge: the fibre velocity depends on dF/dt, which the next solve
  changes freely.)
"""
from __future__ import annotations

import threading
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from exojax.errors import InputError
from exojax.muscles.activation_dynamics import MESH, make_mesh
from exojax.muscles.dynamic_optimization import recruit_dynamic
from exojax.muscles.static_optimization import recruit
from exojax.muscles.tendon import capacity, fibre_state, muscle_params
from exojax.stored import serializable, stored_jit

METHODS = ("static", "dynamic")
TENDONS = ("rigid", "compliant")
COMPLIANT_RATIO = 2.0    # compliant where tendon slack length / optimal fibre length >= this


@serializable
class Groups(NamedTuple):
    muscles: np.ndarray   # (G, Mg) muscle columns of each independent group (leg)
    coords: np.ndarray    # (G, Jg) columns of the recruitment coordinates; J_all = padding


def leg_groups(subject):
    """The legs as independent recruitment groups (no muscle of one leg spans the other's
    coordinates: checked on the moment arms); one group of everything otherwise."""
    human, idx = subject.human, subject.so_coords
    names = [human.coords[i - 6] for i in idx]
    R = np.abs(subject.track.moment_arm[:, idx]).max(axis=0)          # (J, M)
    mus, crd = [], []
    for s in ("r", "l"):
        m = [i for i, n in enumerate(human.muscles) if n.endswith(f"_{s}")]
        c = [j for j, n in enumerate(names) if n.endswith(f"_{s}")]
        mus.append(m)
        crd.append(c)
    covered = (sorted(i for m in mus for i in m) == list(range(len(human.muscles)))
               and sorted(j for c in crd for j in c) == list(range(len(idx))))
    cross = any(R[np.ix_(crd[1 - g], mus[g])].max(initial=0.0) > 0 for g in range(2)) if covered else True
    if cross or len(set(map(len, mus))) != 1:
        return Groups(np.arange(len(human.muscles))[None], np.arange(len(idx))[None])
    J = max(map(len, crd))
    crd = [c + [len(idx)] * (J - len(c)) for c in crd]
    return Groups(np.asarray(mus), np.asarray(crd))


def compliant_muscles(params, ratio=None):
    """(M,) bool: muscles whose tendon slack length is at least ``ratio`` (default
    COMPLIANT_RATIO) optimal fibre lengths."""
    return params.LT / params.L0 >= (COMPLIANT_RATIO if ratio is None else ratio)


def _grouped(groups, tau, R, fmax, fp, solve, w=1.0):
    """Solve each group (vmapped) and scatter back to (T, M) / (T, J); solve(tau, R, fmax, fp,
    w) gets the group's rows' weights (w: a scalar or one per row of tau)."""
    gm, gc = jnp.asarray(groups.muscles), jnp.asarray(groups.coords)
    tg = jax.vmap(lambda c: jnp.take(tau, c, axis=1, mode="fill", fill_value=0.0))(gc)
    Rg = jax.vmap(lambda c, m: jnp.take(jnp.take(R, c, axis=1, mode="fill", fill_value=0.0), m, axis=2))(gc, gm)
    wg = jax.vmap(lambda c: jnp.take(jnp.broadcast_to(w, tau.shape[1]), c, mode="fill", fill_value=1.0))(gc)
    out = jax.vmap(solve)(tg, Rg, fmax[:, gm].transpose(1, 0, 2), fp[:, gm].transpose(1, 0, 2), wg)
    T, M, J = tau.shape[0], fmax.shape[1], tau.shape[1]
    a = jnp.zeros((T, M)).at[:, gm.reshape(-1)].set(out.activation.transpose(1, 0, 2).reshape(T, -1))
    f = jnp.zeros((T, M)).at[:, gm.reshape(-1)].set(out.force.transpose(1, 0, 2).reshape(T, -1))
    res = jnp.zeros((T, J)).at[:, gc.reshape(-1)].set(out.residual.transpose(1, 0, 2).reshape(T, -1), mode="drop")
    return type(out)(a, f, res, jnp.sum(out.cost, axis=0))


def _group_limit(groups, limit):
    """The per-row |residual| limits (a tuple over the rows of tau, inf: none) as one tuple over
    a group's rows (padding: none); every group has the same pattern of rows."""
    if limit is None:
        return None
    lim = np.append(np.asarray(limit, dtype=float), np.inf)
    gc = np.minimum(np.asarray(groups.coords), len(lim) - 1)
    per = lim[gc]
    if not np.all(per == per[0]):
        raise ValueError("recruitment limits differ between the groups' rows")
    return tuple(per[0])


def _dynamic_solve(mesh, iters, limit):
    return lambda t, r, fm, p, wr: recruit_dynamic(t, r, fm, p, mesh, wr, iters, limit=limit)


def dynamic_recruitment(tau, R, fiso, fp, l_mt, v_mt, params, groups, mesh, dt, compliant=None,
                        force_velocity=True, w=100.0, iters=30, limit=None):
    """Dynamic recruitment (see the module docstring) on arrays: tau (T, J), R (T, J, M),
    fiso (T, M) rigid-tendon F0 FL, fp (T, M) rigid-tendon passive force, l_mt / v_mt (T, M)
    muscle-tendon length and velocity; compliant (M,) bool or None for rigid tendons. w: a
    scalar or (J,) row weights; limit: None or a tuple of bounds on the |residual| of each row of
    a group (inf: none; _group_limit), elastic constraints of the final solve."""
    fmax, fp = dynamic_capacity(tau, R, fiso, fp, l_mt, v_mt, params, groups, mesh, dt, compliant,
                                force_velocity, w, iters, limit)
    return _grouped(groups, tau, R, fmax, fp, _dynamic_solve(mesh, iters, limit), w)


def dynamic_capacity(tau, R, fiso, fp, l_mt, v_mt, params, groups, mesh, dt, compliant=None,
                     force_velocity=True, w=100.0, iters=30, limit=None):
    """(fmax, fp) (T, M): the active capacity and passive force the dynamic recruitment's final
    solve uses (compliant: from the tendon forces of a first solve with the isometric capacity)."""
    if compliant is None:
        fmax = capacity(params, *fibre_state(params, l_mt, v_mt), force_velocity)[0] if force_velocity else fiso
        return fmax, fp
    # the first solve only estimates the tendon forces: without the limits, which its isometric
    # capacity would meet differently (the final solve's capacity is then the unlimited one's)
    first = _grouped(groups, tau, R, fiso, fp, _dynamic_solve(mesh, iters, None), w)
    l_m, v_m = fibre_state(params, l_mt, v_mt, first.force, dt, compliant)
    return capacity(params, l_m, v_m, force_velocity)


def static_recruitment(tau, R, fmax, fp, groups, w=100.0, iters=30, chunk=None):
    """Static optimization on arrays, each group (leg) solved on its own: the same optimum as
    the whole problem (the cost separates), at about half the time. chunk: frames solved at a
    time (static_optimization.recruit)."""
    return _grouped(groups, tau, R, fmax, fp, lambda t, r, fm, p, _: recruit(t, r, fm, p, w, iters, chunk))


_static_jit = stored_jit(static_recruitment, "static_recruitment", static_argnames=("iters", "chunk"))
_dynamic_jit = stored_jit(dynamic_recruitment, "dynamic_recruitment",
                          static_argnames=("force_velocity", "iters", "limit"))
_capacity_jit = jax.jit(dynamic_capacity, static_argnames=("force_velocity", "iters", "limit"))


def check_method(method):
    """InputError (named --recruitment) unless method is one of METHODS."""
    if method not in METHODS:
        raise InputError("--recruitment", f"unknown method '{method}' (choose from {', '.join(METHODS)})")


def check_options(method, reserve_weight=100.0, knee_weight=0.0, reserve_limit=None, knee_limit=None):
    """InputError (named by the command-line option) unless the recruitment options are valid."""
    check_method(method)
    if not reserve_weight > 0:
        raise InputError("--reserve-weight", f"reserve weight must be positive, got {reserve_weight}")
    if not knee_weight >= 0:
        raise InputError("--knee-weight", f"knee weight must be >= 0, got {knee_weight}")
    for name, v, unit in (("--reserve-limit", reserve_limit, "Nm"), ("--knee-limit", knee_limit, "body weights")):
        if v is None:
            continue
        if not (np.isfinite(v) and v > 0):
            raise InputError(name, f"limit must be a positive number of {unit}, got {v}")
        if method != "dynamic":
            raise InputError(name, "limits are constraints of the dynamic recruitment: give --recruitment dynamic")


_ARRAYS = {}      # (the track's and model's ids, frames, options) -> (track, model, arrays), newest last
_ARRAYS_LOCK = threading.Lock()
KEEP_ARRAYS = 4


def _arrays(subject, cyc, method, tendon, mesh, force_velocity):
    """The recruitment's per-frame inputs from the HumanTrack (validated method and tendon), kept
    for the track's next recruitment with the same frames (the cases of a study: ~8 ms each)."""
    check_method(method)
    if not isinstance(cyc, slice):
        return _track_arrays(subject, cyc, method, tendon, mesh, force_velocity)
    key = (id(subject.track), id(subject.human), tuple(np.asarray(subject.so_coords).tolist()), cyc.start,
           cyc.stop, cyc.step, method, tendon, mesh, force_velocity)
    with _ARRAYS_LOCK:   # the cases' threads
        hit = _ARRAYS.pop(key, None)    # holds the track and model: their ids stay theirs
        if hit is None:   # concrete, committed arrays even when called under a trace (jit, grad)
            with jax.ensure_compile_time_eval():
                x = _track_arrays(subject, cyc, method, tendon, mesh, force_velocity)
                x = {k: jax.device_put(v, jax.devices()[0]) if isinstance(v, jax.Array) else v for k, v in x.items()}
            hit = (subject.track, subject.human, x)
        _ARRAYS[key] = hit
        while len(_ARRAYS) > KEEP_ARRAYS:
            _ARRAYS.pop(next(iter(_ARRAYS)))
    return dict(hit[2])


def _track_arrays(subject, cyc, method, tendon, mesh, force_velocity):
    tr, idx = subject.track, subject.so_coords
    R, fp = jnp.asarray(tr.moment_arm[cyc][:, idx]), jnp.asarray(tr.fpassive[cyc])
    if method == "static":
        return dict(R=R, fmax=jnp.asarray((tr.fmax if force_velocity else tr.fmax_isometric)[cyc]), fp=fp,
                    groups=leg_groups(subject))
    if tendon not in TENDONS:
        raise InputError("--tendon", f"unknown tendon model '{tendon}' (choose from {', '.join(TENDONS)})")
    params = muscle_params(subject.human.model)
    dt = float(tr.time[1] - tr.time[0])
    compliant = compliant_muscles(params) if tendon == "compliant" and force_velocity else None
    return dict(R=R, fiso=jnp.asarray(tr.fmax_isometric[cyc]), fp=fp, l_mt=jnp.asarray(tr.muscle_length[cyc]),
                v_mt=jnp.asarray(tr.muscle_velocity[cyc]), params=params, groups=leg_groups(subject),
                mesh=make_mesh(len(tr.time[cyc]), dt, mesh), dt=dt, compliant=compliant,
                force_velocity=force_velocity)


def muscle_recruitment(subject, tau, force_velocity=True, frames=None, method="static",
                       tendon="compliant", mesh=MESH, chunk=None, reserve_weight=100.0, knee_weight=0.0,
                       shank_external=None, reserve_limit=None, knee_limit=None, warn=warnings.warn):
    """Recruitment over the moving leg coordinates (both legs, all 80 muscles), on the reported
    cycle (or the track ``frames`` slice); tau has one row per frame.

    method: 'static' (the paper's method, rigid tendons) or 'dynamic' (activation dynamics over
    the cycle; tendon 'compliant' or 'rigid'; mesh: node spacing, s). force_velocity=False uses
    the isometric capacity F0*FL(l) (rigid tendon): with a rigid tendon the whole
    muscle-tendon velocity is attributed to the fibres, which understates the force of
    long-tendon muscles (soleus, gastrocnemii) in running push-off. chunk (static): frames
    solved at a time, for a large outer vmap over designs (exojax sweep); results are the same.
    reserve_weight: w of the cost sum a^2 + w |C|^2 (C in Nm; the paper's 100; Moco's reserves
    of optimal force 1 Nm correspond to w = 1). knee_weight (a float): adds knee_weight (F / BW)^2 per
    frame and knee, F the axial knee joint reaction force (a joint-load term, as Moco's
    MocoJointReactionGoal; 0: the paper's cost); shank_external (T, 2, 3): the other external
    forces on each shank and foot (GRF, tibia strap; legs r, l), needed when knee_weight > 0 or
    knee_limit is given. reserve_limit (Nm) and knee_limit (body weights), dynamic only: bounds
    on every reserve torque and on each knee's |axial JRF| on every frame (constraints of the
    QP, as Moco's path constraints), elastic: met on every frame where some recruitment meets
    them, exceeded by the least total amount elsewhere, with a warning naming the option (when
    the result is concrete) through warn(message).
    """
    cyc = subject.cycle if frames is None else frames
    x = _arrays(subject, cyc, method, tendon, mesh, force_velocity)
    tau, w = tau[:, subject.so_coords], jnp.asarray(reserve_weight, dtype=float)
    J = tau.shape[1]
    knee = bool(knee_weight) or knee_limit is not None
    if knee:
        # static: rows scaled so that the scalar w gives them knee_weight; dynamic: rows in body
        # weights with their own weight
        scale = 1.0 if method == "dynamic" else jnp.sqrt(knee_weight / w)
        tk, Rk = knee_rows(subject, cyc, shank_external, scale)
        tau, x["R"] = jnp.concatenate([tau, tk], 1), jnp.concatenate([x["R"], Rk], 1)
        x["groups"] = _with_knee_rows(x["groups"], J)
        if method == "dynamic":
            w = jnp.concatenate([jnp.full(J, w), jnp.full(2, float(knee_weight))])
    limit = None
    if reserve_limit is not None or knee_limit is not None:
        none = float("inf")
        limit = tuple([none if reserve_limit is None else float(reserve_limit)] * J
                      + ([none if knee_limit is None else float(knee_limit)] * 2 if knee else []))
    if method == "static":
        out = _static_jit(tau, x["R"], x["fmax"], x["fp"], x["groups"], w, chunk=chunk)
    else:
        out = _dynamic_jit(tau, **x, w=w, limit=_group_limit(x["groups"], limit))
    if limit is not None:
        _check_limits(out.residual, limit, J, subject.track.time[cyc], warn)
    return out._replace(residual=out.residual[:, :J]) if knee else out


def _check_limits(residual, limit, J, time, warn):
    """Warn (naming the option) when a concrete solution exceeds a limit: no recruitment meets
    it on those frames (the elastic rows' least total excess)."""
    if isinstance(residual, jax.core.Tracer):
        return
    res = np.abs(np.asarray(residual))
    bad = res - np.asarray(limit) > 1e-6 * np.asarray(limit)
    for cols, name in ((slice(0, J), "--reserve-limit"), (slice(J, None), "--knee-limit")):
        b = bad[:, cols]
        if b.any():
            r = np.where(b, res[:, cols], 0.0)
            t, j = np.unravel_index(np.argmax(r), r.shape)
            warn(f"{name} {limit[cols][j]:g}: exceeded on {int(b.any(1).sum())} of {len(b)} frames, "
                 f"up to {r[t, j]:.4g} at t = {time[t]:.3f} s: no recruitment meets it there "
                 "(the least total excess; exojax.muscles.bounds gives the floor)")


def knee_rows(subject, cyc, shank_external, scale):
    """Two rows (knee r, l) to append to the recruitment's tau (T, 2) and R (T, 2, M): the
    residual of each is scale x the axial knee joint reaction force in body weights
    (exojax.muscles.joint_reaction: F = inertial - external - sum_m dir_m f_m along the tibia)."""
    if shank_external is None:
        raise ValueError("knee_weight > 0 needs shank_external, the GRF and strap forces on each shank")
    tr, human = subject.track, subject.human
    y = jnp.asarray(tr.xmat[cyc][:, [human.body("tibia_r"), human.body("tibia_l")]][..., 1])   # (T, 2, 3)
    s = scale / subject.body_weight
    tk = s * jnp.einsum("tki,tki->tk", jnp.asarray(tr.shank_inertial[cyc]) - shank_external, y)
    Rk = s * jnp.einsum("tkmi,tki->tkm", jnp.asarray(tr.shank_muscle_dir[cyc]), y)
    return tk, Rk


def _with_knee_rows(groups, J):
    """Groups with the knee rows J (r), J + 1 (l) added to their legs (both to a single group)."""
    crd = [list(c[c < J]) for c in groups.coords]
    crd = [c + [J + g] for g, c in enumerate(crd)] if len(crd) == 2 else [crd[0] + [J, J + 1]]
    n = max(map(len, crd))
    return Groups(groups.muscles, np.asarray([c + [J + 2] * (n - len(c)) for c in crd]))


def recruitment_capacity(subject, tau, method="static", tendon="compliant", mesh=MESH, reserve_weight=100.0,
                         force_velocity=True):
    """(fmax, fp) (T, M) on the reported cycle: the active capacity and passive force the
    recruitment's (final) solve uses, e.g. for exojax.muscles.bounds."""
    x = _arrays(subject, subject.cycle, method, tendon, mesh, force_velocity)
    if method == "static":
        return np.asarray(x["fmax"]), np.asarray(x["fp"])
    fmax, fp = _capacity_jit(jnp.asarray(tau)[:, subject.so_coords], **x, w=reserve_weight)
    return np.asarray(fmax), np.asarray(fp)
