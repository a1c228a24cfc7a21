"""The exo's start-up transient: decay rates of the strap modes and what is left after a lead-in.

The straps are fitted with the human standing (exojax.exo.hybrid.standing_pose: their rest
points depend neither on the motion nor on the lead-in); the exo starts at the human's joint
angles and rates a lead-in before the reported cycle and settles onto its periodic motion
through the damped strap springs. Linearized about a frame, the exo joints obey
M q'' + C q' + K q = 0 with K = sum_k J_k^T R_k diag(k) R_k^T J_k (C likewise with the damping):
the slowest decay rate among its modes bounds how long the transient lasts. The matrices come
from MuJoCo C on the exo model with the design's bodies (a compiled MJX program for them cost a
cold run 5-8 s of compile); tests/test_settling.py checks them against MJX's mass matrix and
finite differences of the hybrid step's strap forces.
"""
from __future__ import annotations

import math
import threading

import jax
import mujoco
import numpy as np

from exojax.exo.hybrid import STRAP_EXO_BODY, STRAPS, exo_arrays, strap_sites
from exojax.human.track import LOAD_BODIES

TRANSIENT_LEFT = 1e-3   # start-up transient left at the reported cycle: --lead-in auto's target, warned above
LEAD_STEP = 0.05        # s; --lead-in auto rounds up to this (few distinct simulation lengths to compile)
LEAD_IN_MAX = 1.0       # s of motion prepared before the cycle for --lead-in auto
_BODY_FIELDS = ("body_pos", "body_quat", "body_ipos", "body_iquat", "body_mass", "body_inertia")


def design_bodies(static):
    """design -> (the exo model's body arrays for it, human-side strap sites): one small jit."""
    def bodies(design):
        mx = exo_arrays(static.mx, design, static.fit)
        return {f: getattr(mx, f) for f in _BODY_FIELDS}, strap_sites(design, static)
    return jax.jit(bodies)


class StrapModes:
    """The linearized exo + straps of one design at frames of the inputs, on a MuJoCo C model.

    model: the exo MjModel (exojax.exo.model.exo_mjmodel()), overwritten with the design's
    bodies (design_bodies(static)(design)); x0: the pose where the straps are fitted (a Pose or an
    Inputs frame; static.fitting in the simulation)."""

    def __init__(self, model, bodies, design, x0):
        arrays, sites = bodies
        for f, v in arrays.items():
            getattr(model, f)[:] = np.asarray(v)
        model.body_sameframe[:] = 0    # inertial frames moved: MuJoCo's shortcuts no longer hold
        model.body_simple[:] = 0
        model.dof_simplenum[:] = 0
        self.m, self.d = model, mujoco.MjData(model)
        self.sites = np.asarray(sites)
        self.k = {s: np.asarray(design["strap"][s]["k"], float) for s in ("femur", "tibia")}
        self.c = {s: np.asarray(design["strap"][s]["c"], float) for s in ("femur", "tibia")}
        self._pose(x0)
        # exo-side strap points in their bodies' frames: on the human's where fitted
        self.local = [self.d.xmat[STRAP_EXO_BODY[n]].reshape(3, 3).T
                      @ (self._human_point(x0, k) - self.d.xpos[STRAP_EXO_BODY[n]]) for k, n in enumerate(STRAPS)]

    def _pose(self, x):
        self.d.qpos[:] = np.concatenate([x.root_qpos, x.exo_q])
        mujoco.mj_kinematics(self.m, self.d)
        mujoco.mj_comPos(self.m, self.d)

    def _human_point(self, x, k):
        return x.body_pos[LOAD_BODIES.index(STRAPS[k])] + x.seg_R[k] @ self.sites[k]

    def matrices(self, x):
        """(M, K, C) 6 x 6 exo-joint mass, strap stiffness and strap damping matrices at frame x."""
        m, d = self.m, self.d
        self._pose(x)
        mujoco.mj_crb(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        K, C = np.zeros((6, 6)), np.zeros((6, 6))
        jacp = np.zeros((3, m.nv))
        for k, name in enumerate(STRAPS):
            b = STRAP_EXO_BODY[name]
            point = d.xpos[b] + d.xmat[b].reshape(3, 3) @ self.local[k]
            mujoco.mj_jac(m, d, jacp, None, point, b)
            JR = jacp[:, 6:].T @ x.seg_R[k]                   # (6 exo joints, 3 strap axes)
            seg = name.split("_")[0]
            K += (JR * self.k[seg]) @ JR.T
            C += (JR * self.c[seg]) @ JR.T
        return M[6:, 6:], K, C

    def slowest_rate(self, xs):
        """Smallest modal decay rate (1/s, -Re of the eigenvalues) over the frames xs."""
        rates = []
        for x in xs:
            M, K, C = self.matrices(x)
            A = np.block([[np.zeros((6, 6)), np.eye(6)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
            rates.append(-np.linalg.eigvals(A).real.max())
        return float(min(rates))


def cycle_frames(subject, n=10):
    """n evenly spaced frames of the reported cycle, as track indices (where the modes are taken)."""
    return subject.n_lead + np.linspace(0, len(subject.cycle_time) - 1, n).astype(int)


def _frame(inputs, i):
    return jax.tree_util.tree_map(lambda a: np.asarray(a[i]), inputs)


def decay_rate_fn(model, static, inputs, frames):
    """design -> smallest modal decay rate (1/s) of the linearized exo + straps over the given
    frames of the inputs (cycle_frames), the straps fitted where the simulation fits them
    (static.fitting). model: the exo MjModel (kept for this function; calls are serialized)."""
    xs = [_frame(inputs, i) for i in frames]
    x0 = static.fitting
    bodies, lock = design_bodies(static), threading.Lock()

    def rate(design):
        with lock:
            return StrapModes(model, bodies(design), design, x0).slowest_rate(xs)
    return rate


def settle(subject, design, dt, left=TRANSIENT_LEFT, step=LEAD_STEP):
    """--lead-in auto: the subject with the shortest lead-in, a multiple of ``step`` s and at most
    what it has, after which the design's slowest strap mode leaves at most ``left`` of the exo's
    start-up transient (exp(-rate x lead-in), the rate Study.transient reports)."""
    from exojax._mjx import mjx
    from exojax.exo.hybrid import make_inputs, make_static
    from exojax.exo.model import exo_mjmodel
    model = exo_mjmodel()
    inputs = make_inputs(subject)
    rate = decay_rate_fn(model, make_static(subject, mjx.put_model(model)), inputs, cycle_frames(subject))(design)
    if not rate > 0:    # an undamped or unstable mode: all the lead-in there is (Study warns)
        return subject
    per_step = max(1, round(step / dt))
    n = per_step * math.ceil(math.log(1 / left) / rate / (per_step * dt) - 1e-9)
    return subject.with_lead_in(min(n, subject.n_lead))


def periodicity_error(exo, human_q):
    """How far the exo is from periodic over the reported cycle: the change between its first and
    last frame of the exo's deviation from the human joint angles it follows (max over joints, rad)
    and of the strap forces (max, N). human_q: (T, 6) those human angles (Inputs.exo_q)."""
    dev = np.asarray(exo.q) - np.asarray(human_q)
    strap = np.asarray(exo.strap)
    return {"exo_deviation_rad": float(np.max(np.abs(dev[-1] - dev[0]))),
            "strap_force_n": float(np.max(np.abs(strap[-1] - strap[0])))}
