"""Human loads over the track: predicted (or measured) GRF, then joint torques by inverse dynamics."""
from __future__ import annotations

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
