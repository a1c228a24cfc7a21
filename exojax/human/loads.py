"""Human loads over the track: predicted (or measured) GRF, then joint torques by inverse dynamics."""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from exojax.errors import InputError
from exojax.human.grf import predict_grf
from exojax.human.inverse_dynamics import joint_torques
from exojax.human.spec import SIDES


def foot_points(track):
    """(T, 2, 2) horizontal position of each foot's lowest point."""
    return np.stack([track.foot_x, track.foot_pos[:, :, 1]], axis=-1)


def human_loads(subject, extra_wrench=None, use_measured=False):
    """GRF (predicted, or measured) and joint torques. extra_wrench: (T, 6) other external loads."""
    tr = subject.track
    if use_measured and subject.measured is None:
        raise InputError("--use-measured-grf", "needs --grf with measured ground reaction forces")
    measured = None
    if use_measured:
        measured = tuple(np.stack([getattr(subject.measured, q)[s] for s in SIDES], 1) for q in ("force", "moment"))
    feet = FootTrack(tr.tau_free, tr.foot_jacp, tr.foot_jacr, tr.foot_pos)
    return _loads(tr.wrench, extra_wrench, subject.contact, foot_points(tr), subject.ground_z, measured, feet)


class FootTrack(NamedTuple):
    """The part of the HumanTrack that inverse dynamics under GRF needs."""
    tau_free: np.ndarray
    foot_jacp: np.ndarray
    foot_jacr: np.ndarray
    foot_pos: np.ndarray


@jax.jit
def _loads(wrench, extra_wrench, contact, foot_xy, ground_z, measured, feet):
    # one compiled function (not ~100 eagerly dispatched ops, each compiled on its own)
    required = wrench if extra_wrench is None else wrench - extra_wrench
    grf = predict_grf(required, contact, foot_xy, ground_z)
    if measured is not None:
        F, M = measured
        supplied = jnp.concatenate([F.sum(1), M.sum(1)], axis=1)
        grf = grf._replace(force=F, moment=M, residual=required - supplied)
    return grf, joint_torques(feet, grf.force, grf.moment)
