"""The subject: motion file -> one gait cycle -> HumanTrack (everything that depends only on the motion)."""
from __future__ import annotations

import warnings
import dataclasses
from dataclasses import dataclass

import numpy as np

from exojax.errors import InputError
from exojax.human.grf import detect_contact, ground_height
from exojax.human.kinematics import R_WG
from exojax.human.model import load_human
from exojax.human.motion import build_motion
from exojax.human.spec import LEG_COORDS, SIDES
from exojax.human.track import cached_track, support_signals
from exojax.progress import progress

LEG_SLICE = slice(6, 6 + 2 * len(LEG_COORDS))   # leg coordinates in the independent set


@dataclass
class Subject:
    human: object
    motion: object
    track: object         # HumanTrack over the lead-in and one gait cycle, step dt
    contact: np.ndarray   # (T, 2) foot contact (r, l)
    ground_z: float
    measured: object      # measured GroundForces (world frame) on track times, or None
    so_coords: np.ndarray  # independent-coordinate indices solved by static optimization
    n_lead: int = 0        # frames before the reported gait cycle

    @property
    def cycle(self):
        """Slice of the track's frames that is the reported gait cycle."""
        return slice(self.n_lead, None)

    @property
    def cycle_time(self):
        return self.track.time[self.cycle]

    def measured_force(self):
        """(T_cycle, 2, 3) measured GRF (world) over the reported cycle, or None."""
        if self.measured is None:
            return None
        return np.stack([self.measured.force[s] for s in SIDES], axis=1)[self.cycle]

    @property
    def body_weight(self):
        return self.human.mass * 9.81

    def with_lead_in(self, n):
        """The same subject with its track starting n (<= n_lead) frames before the reported cycle
        (the frames as prepare(lead_in=n dt) gives them; the ground height stays the one estimated
        over the longer track)."""
        if not 0 <= n <= self.n_lead:
            raise ValueError(f"lead-in of {n} frames outside 0..{self.n_lead}")
        k = self.n_lead - n
        track = type(self.track)(**{f.name: getattr(self.track, f.name)[k:] for f in dataclasses.fields(self.track)})
        measured = self.measured
        if measured is not None:
            measured = type(measured)({s: v[k:] for s, v in measured.force.items()},
                                      {s: v[k:] for s, v in measured.moment.items()})
        return dataclasses.replace(self, track=track, contact=self.contact[k:], measured=measured, n_lead=n)


def _strikes_from_contact(t, c_left):
    rise = np.nonzero((c_left[1:] > 0) & (c_left[:-1] == 0))[0] + 1
    return t[rise]


EDGE_S = 0.1   # filter edge effects: no simulation this close to the ends of the motion


def find_cycle(human, table, cutoff_hz, grf=None, lead_in=0.0):
    """(start, end) of a complete left-strike-to-left-strike cycle: the first one that starts at
    least ``lead_in`` s into the motion, else the last one."""
    if grf is not None:
        if grf.time[-1] <= table.time[0] or grf.time[0] >= table.time[-1]:
            raise InputError(grf.path, f"its time {grf.time[0]:g}-{grf.time[-1]:g} s does not overlap the motion's "
                                       f"{table.time[0]:g}-{table.time[-1]:g} s (another trial?)")
        from exojax.signal import foot_strikes_from_grf
        strikes = foot_strikes_from_grf(grf.time, grf.force["l"][:, 1])
        src = grf.path
    else:
        coarse = build_motion(table, (table.time[0], table.time[-1]), cutoff_hz)
        t = coarse.t_raw
        c = detect_contact(*support_signals(human, t, *coarse.evaluate(t)), human.mass * 9.81)
        strikes = _strikes_from_contact(t, c[:, 1])
        src = table.path
    t0, t1 = table.time[0] + EDGE_S, table.time[-1] - EDGE_S
    strikes = np.asarray([s for s in strikes if t0 <= s <= t1])
    if len(strikes) < 2:
        raise InputError(src, f"no complete gait cycle (need 2 left foot strikes, found {len(strikes)})")
    late = np.nonzero(strikes[:-1] >= t0 + lead_in)[0]
    k = late[0] if len(late) else len(strikes) - 2
    return float(strikes[k]), float(strikes[k + 1])


def prepare(motion_path=None, grf_path=None, mass=None, model_path=None, cutoff_hz=12.0, dt=0.001,
            lead_in=0.0):
    """Load everything that depends only on the human motion (the expensive part, done once).

    The track starts up to ``lead_in`` s before the reported gait cycle (exo start-up transient).
    """
    from exojax.io.opensim import read_grf, read_motion
    if dt <= 0 or dt > 0.02:
        raise InputError("--dt", f"time step must be in (0, 0.02] s, got {dt}")
    if motion_path is None:
        from exojax.human.default_motion import DEFAULT_MASS_KG, default_motion
        table = default_motion(n_cycles=4)
        mass = DEFAULT_MASS_KG if mass is None and model_path is None else mass
    else:
        table = read_motion(motion_path)
    grf = read_grf(grf_path) if grf_path is not None else None
    progress("building the human model")
    human = load_human(mass=mass, model_path=model_path)
    cycle = find_cycle(human, table, cutoff_hz, grf, lead_in)
    motion = build_motion(table, cycle, cutoff_hz, grf)
    start = max(cycle[0] - lead_in, table.time[0] + EDGE_S)
    n_lead = int(np.floor((cycle[0] - start) / dt + 1e-9))
    t = np.concatenate([cycle[0] - dt * np.arange(n_lead, 0, -1), motion.times(dt)])
    progress(f"HumanTrack: {len(t)} frames, gait cycle {cycle[0]:.3f}-{cycle[1]:.3f} s"
             + (f" after {n_lead * dt:.2f} s lead-in" if n_lead else ""))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # coordinate warnings were already given once
        track = cached_track(human, t, *motion.evaluate(t), pull_from=n_lead)
    contact = detect_contact(track.wrench[:, 2], track.foot_low, human.mass * 9.81)
    measured = motion.grf_at(t)
    if measured is not None:
        measured.force = {s: measured.force[s] @ R_WG.T for s in SIDES}
        measured.moment = {s: measured.moment[s] @ R_WG.T for s in SIDES}
    return Subject(human, motion, track, contact, ground_height(track.foot_low, contact), measured,
                   recruitment_coordinates(human, motion), n_lead)


def recruitment_coordinates(human, motion):
    """Leg coordinates that move: locked ones (constant in the motion, e.g. subtalar and mtp in
    many IK results) carry their load through the joint structure, as in OpenSim's SO tool."""
    idx = np.arange(LEG_SLICE.start, LEG_SLICE.stop)
    moving = np.ptp(motion.q_filtered[:, idx], axis=0) > 1e-6
    return idx[moving]


def cycle_part(subject, tree):
    """The reported gait cycle's frames of every (T, ...) array in a pytree."""
    import jax
    return jax.tree_util.tree_map(lambda a: a[subject.cycle], tree)
