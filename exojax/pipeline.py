"""The human pipeline: motion -> HumanTrack -> predicted GRF -> inverse dynamics -> static optimization."""
from __future__ import annotations

import sys
import warnings
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from exojax.errors import InputError
from exojax.grf import detect_contact, ground_height, predict_grf
from exojax.human_model import LEG_COORDS, SIDES, load_human
from exojax.human_track import build_track
from exojax.inverse_dynamics import joint_torques
from exojax.kinematics import R_WG
from exojax.motion import build_motion
from exojax.recruitment import recruit

LEG_SLICE = slice(6, 6 + 2 * len(LEG_COORDS))   # leg coordinates in the independent set


def progress(msg):
    print(f"exojax: {msg}", file=sys.stderr, flush=True)


@dataclass
class Subject:
    human: object
    motion: object
    track: object         # HumanTrack over one gait cycle at step dt
    contact: np.ndarray   # (T, 2) foot contact (r, l)
    ground_z: float
    measured: object      # measured GroundForces (world frame) on track times, or None

    @property
    def body_weight(self):
        return self.human.mass * 9.81


def _strikes_from_contact(t, c_left):
    rise = np.nonzero((c_left[1:] > 0) & (c_left[:-1] == 0))[0] + 1
    return t[rise]


def find_cycle(human, table, cutoff_hz, grf=None):
    """(start, end) of the first complete left-strike-to-left-strike cycle."""
    if grf is not None:
        from exojax.signal import foot_strikes_from_grf
        strikes = foot_strikes_from_grf(grf.time, grf.force["l"][:, 1])
        src = grf.path
    else:
        coarse = build_motion(table, (table.time[0], table.time[-1]), cutoff_hz)
        t = coarse.t_raw
        tr = build_track(human, t, *coarse.evaluate(t))
        c = detect_contact(tr.wrench[:, 2], tr.foot_low, human.mass * 9.81)
        strikes = _strikes_from_contact(t, c[:, 1])
        src = table.path
    if len(strikes) < 2:
        raise InputError(src, f"no complete gait cycle (need 2 left foot strikes, found {len(strikes)})")
    return float(strikes[0]), float(strikes[1])


def prepare(motion_path=None, grf_path=None, mass=None, model_path=None, cutoff_hz=12.0, dt=0.001):
    """Load everything that depends only on the human motion (the expensive part, done once)."""
    from exojax.io.opensim import read_grf, read_motion
    if dt <= 0 or dt > 0.02:
        raise InputError("--dt", f"time step must be in (0, 0.02] s, got {dt}")
    if motion_path is None:
        from exojax.default_motion import DEFAULT_MASS_KG, default_motion
        table = default_motion(n_cycles=3)
        mass = DEFAULT_MASS_KG if mass is None and model_path is None else mass
    else:
        table = read_motion(motion_path)
    grf = read_grf(grf_path) if grf_path is not None else None
    progress("building the human model")
    human = load_human(mass=mass, model_path=model_path)
    cycle = find_cycle(human, table, cutoff_hz, grf)
    motion = build_motion(table, cycle, cutoff_hz, grf)
    t = motion.times(dt)
    progress(f"HumanTrack: {len(t)} frames over the gait cycle {cycle[0]:.3f}-{cycle[1]:.3f} s")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # coordinate warnings were already given once
        track = build_track(human, t, *motion.evaluate(t))
    contact = detect_contact(track.wrench[:, 2], track.foot_low, human.mass * 9.81)
    measured = motion.grf_at(t)
    if measured is not None:
        measured.force = {s: measured.force[s] @ R_WG.T for s in SIDES}
        measured.moment = {s: measured.moment[s] @ R_WG.T for s in SIDES}
    return Subject(human, motion, track, contact, ground_height(track.foot_low, contact), measured)


def foot_points(track):
    """(T, 2, 2) horizontal position of each foot's lowest point."""
    return np.stack([track.foot_x, track.foot_pos[:, :, 1]], axis=-1)


def human_loads(subject, extra_wrench=None, use_measured=False):
    """GRF (predicted, or measured) and joint torques. extra_wrench: (T, 6) other external loads."""
    tr = subject.track
    required = jnp.asarray(tr.wrench)
    if extra_wrench is not None:
        required = required - extra_wrench
    grf = predict_grf(required, jnp.asarray(subject.contact), jnp.asarray(foot_points(tr)),
                      subject.ground_z)
    if use_measured:
        if subject.measured is None:
            raise InputError("--use-measured-grf", "needs --grf with measured ground reaction forces")
        F = jnp.asarray(np.stack([subject.measured.force[s] for s in SIDES], 1))
        M = jnp.asarray(np.stack([subject.measured.moment[s] for s in SIDES], 1))
        supplied = jnp.concatenate([F.sum(1), M.sum(1)], axis=1)
        grf = grf._replace(force=F, moment=M, residual=required - supplied)
    return grf, joint_torques(tr, grf.force, grf.moment)


def muscle_recruitment(subject, tau):
    """Static optimization over the leg coordinates (both legs, all 80 muscles)."""
    tr = subject.track
    return recruit(tau[:, LEG_SLICE], jnp.asarray(tr.moment_arm[:, LEG_SLICE]),
                   jnp.asarray(tr.fmax), jnp.asarray(tr.fpassive))


def run_noexo(subject, use_measured=False):
    grf, tau = human_loads(subject, use_measured=use_measured)
    so = muscle_recruitment(subject, tau)
    return {"grf": grf, "tau": tau, "recruitment": so}
