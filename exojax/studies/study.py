"""The paper's four-case study: no exo, passive exo, MIC and MAC controllers."""
from __future__ import annotations

import math
import warnings
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import numpy as np

from exojax.exo.controllers import CONTROLLERS
from exojax.exo.design import check_fit
from exojax.exo.hybrid import make_inputs, make_static, shank_external, simulate
from exojax.exo.settling import LEAD_IN_MAX, TRANSIENT_LEFT, cycle_frames, decay_rate_fn, periodicity_error, settle
from exojax.human.grf import GRF
from exojax.human.loads import human_loads
from exojax.human import subject as human_subject
from exojax.human.subject import cycle_part
from exojax.muscles.joint_reaction import SIDE_INDEX, axial, knee_force
from exojax.muscles.recruitment import muscle_recruitment
from exojax.progress import progress
from exojax.stored import stored_jit
from exojax.studies.divergence import check_simulation


MAC_STABLE_DT = 0.001   # s; measured on the default cycle (experiments/mac_time_step.py)


class Study:
    """Everything shared by the cases of one subject: inputs, compiled simulators."""

    def __init__(self, subject, dt, force_velocity=True, use_measured=False, recruitment="static",
                 reserve_weight=100.0, knee_weight=0.0, reserve_limit=None, knee_limit=None):
        from exojax._mjx import mjx
        from exojax.exo.model import exo_mjmodel
        self.subject, self.dt = subject, dt
        self.force_velocity, self.use_measured = force_velocity, use_measured
        self.recruitment = recruitment   # muscle recruitment method: 'static' | 'dynamic'
        self.reserve_weight = reserve_weight   # w of the recruitment cost sum a^2 + w |C|^2
        self.knee_weight = knee_weight   # knee-load term of the cost (0: the paper's)
        self.reserve_limit, self.knee_limit = reserve_limit, knee_limit   # limits (dynamic)
        exo_model = exo_mjmodel()
        self.static = make_static(subject, mjx.put_model(exo_model))
        self.inputs = jax.device_put(make_inputs(subject), jax.devices()[0])   # committed: no copy per call
        self._sim = {}
        self._any = None   # the cases' simulator (_simulate_case)
        self._decay_rate = decay_rate_fn(exo_model, self.static, self.inputs, cycle_frames(subject))
        self._rates = {}   # design -> slowest strap-mode decay rate

    def simulator(self, controller):
        """design, inputs -> StepOut per frame, for one controller (compiled on first use)."""
        if controller not in self._sim:
            self._warn_step(controller)
            st, dt = self.static, self.dt
            self._sim[controller] = jax.jit(lambda d, x: simulate(d, st, x, controller, dt))
        return self._sim[controller]

    def _warn_step(self, controller):
        if controller == "mac" and self.dt > MAC_STABLE_DT * (1 + 1e-9):
            warnings.warn(f"--dt {self.dt:g} s: MAC's hybrid step is unstable above {MAC_STABLE_DT:g} s "
                          "with the paper's straps (peak strap force 1.5-7 kN at 1.5-2 ms against 0.97 kN "
                          "at 1 ms and 0.5 ms); its results at this step are not trustworthy")

    def _case_simulator(self):
        """The cases' simulation: one program for the three controllers (the controller is an
        argument), kept across processes (exojax.stored)."""
        if self._any is None:
            st, dt = self.static, self.dt
            self._any = stored_jit(lambda d, x, c: simulate(d, st, x, c, dt), "simulate", closure=(st, dt))
        return self._any

    def _simulate_case(self, controller, design):
        return self._case_simulator()(design, self.inputs, jnp.int32(CONTROLLERS.index(controller)))

    def prefetch(self, cases, design, source=None):
        """Compile (or load) the exo cases' programs in background threads while the caller runs
        other cases; returns the threads."""
        if not any(c in CONTROLLERS for c in cases):
            return []
        check_fit(design, self.static.fit, source or "paper design")
        return [self._case_simulator().prefetch(design, self.inputs, jnp.int32(0))]

    def run(self, case, design, source=None):
        """One case. source: the design's file (None: the paper's design), named by errors."""
        return self.run_cases([case], design, source)[case]

    def run_cases(self, cases, design, source=None, done=None):
        """The cases concurrently, one thread each: XLA runs without the GIL, so the simulations
        and recruitments share the cores (four default cases warm on 2 cores: ~0.45 s against
        ~0.7 s one after another). Warnings come in case order once all have run; the first
        case's error (in case order) is raised. done(case): called as each case finishes."""
        for c in cases:
            self._warn_step(c)
        if any(c in CONTROLLERS for c in cases):
            self._case_simulator()    # one simulator shared by the threads (it compiles once)

        def one(c):
            out = self._run(c, design, source)
            if done is not None:
                done(c)
            return out
        with ThreadPoolExecutor(len(cases)) as pool:
            futures = {c: pool.submit(one, c) for c in cases}
        runs = {c: futures[c].result() for c in cases}
        for c in cases:
            for note in runs[c][1]:
                warnings.warn(note)
        return {c: runs[c][0] for c in cases}

    def _run(self, case, design, source):
        """One case's result and its warnings (messages; threads cannot catch warnings)."""
        sub = self.subject
        user_motion = None if sub.motion.source.startswith("<") else sub.motion.source
        blame = user_motion if case == "noexo" or source is None else source
        # outputs as numpy from here on: slicing and checks without compiling small programs
        if case == "noexo":
            grf, tau = cycle_part(sub, _numpy(human_loads(sub, use_measured=self.use_measured)))
            exo = None
        else:
            check_fit(design, self.static.fit, source or "paper design")
            out = _numpy(self._simulate_case(case, design))
            check_simulation(case, sub.track.time, out._asdict(), blame, out.q - np.asarray(self.inputs.exo_q))
            exo = cycle_part(sub, out)
            grf = GRF(exo.grf_force, exo.grf_cop, exo.grf_free, exo.grf_moment, exo.residual)
            tau = exo.tau
        notes = []    # a limit no recruitment of this case's torques meets, named with the case
        so = self.recruit(tau, grf.force, exo, warn=lambda m: notes.append(f"case {case}: {m}"))
        check_simulation(case, sub.cycle_time, {"joint torque": tau, "GRF": grf.force,
                                                "muscle activation": so.activation}, blame)
        result = {"grf": grf, "tau": tau, "recruitment": so, "exo": exo}
        if exo is not None:
            result["transient"] = tr = self.transient(design, exo)
            if tr["transient_left"] > TRANSIENT_LEFT:
                notes.append(f"case {case}: {tr['lead_in_s']:.2f} s of motion before the reported cycle leaves "
                              f"{tr['transient_left']:.1%} of the exo's start-up transient in it (slowest strap "
                              f"mode {tr['slowest_strap_mode_per_s']:.1f} 1/s); give --lead-in, or a motion that "
                              "starts earlier")
        result["knee_jrf"] = knee_jrf(sub, result, "l")      # the paper's (Figure 11)
        result["knee_jrf_r"] = knee_jrf(sub, result, "r")
        return result, notes

    def recruit(self, tau, grf_force, exo=None, frames=None, method=None, **options):
        """Muscle recruitment of cycle torques with this study's options (method: override);
        grf_force and exo (StepOut frames, None: no exo) give the shanks' external forces when
        the knee rows need them. options: further muscle_recruitment arguments."""
        knee = bool(self.knee_weight) or self.knee_limit is not None
        return muscle_recruitment(self.subject, tau, self.force_velocity, frames, method or self.recruitment,
                                  reserve_weight=self.reserve_weight, knee_weight=self.knee_weight,
                                  reserve_limit=self.reserve_limit, knee_limit=self.knee_limit,
                                  shank_external=shank_external(grf_force, exo) if knee else None, **options)

    def transient(self, design, exo):
        """The lead-in's start-up transient: the slowest strap mode's decay rate, the fraction of the
        initial transient it leaves (exp(-rate * lead-in)), and the measured periodicity error."""
        key = tuple(float(v) for leaf in jax.tree_util.tree_leaves(design) for v in np.ravel(leaf))
        if key not in self._rates:
            self._rates[key] = self._decay_rate(design)
        rate, lead = self._rates[key], self.subject.n_lead * self.dt
        return {"lead_in_s": lead, "slowest_strap_mode_per_s": rate, "transient_left": math.exp(-rate * lead),
                "periodicity": periodicity_error(exo, np.asarray(self.inputs.exo_q)[self.subject.cycle])}


def prepare_subject(motion=None, grf=None, mass=None, model=None, cutoff=12.0, dt=0.001, lead_in="auto",
                    design=None):
    """prepare() with the commands' --lead-in: seconds, or 'auto': the shortest lead-in (a multiple
    of 50 ms, at most 1 s) after which the design's slowest strap mode leaves at most 0.1 % of the
    exo's start-up transient (exojax.exo.settling.settle). design None: no exo case, no lead-in."""
    prepare = human_subject.prepare
    if design is None:
        return prepare(motion, grf, mass, model, cutoff, dt)
    if lead_in != "auto":
        return prepare(motion, grf, mass, model, cutoff, dt, lead_in=lead_in)
    sub = settle(prepare(motion, grf, mass, model, cutoff, dt, lead_in=LEAD_IN_MAX), design, dt)
    progress(f"lead-in {sub.n_lead * dt:.2f} s (auto: the design's start-up transient settled to "
             f"{TRANSIENT_LEFT:.1%})")
    return sub


def knee_jrf(subject, result, side):
    """Axial knee joint reaction force (N, compression negative) over the reported cycle."""
    tr = subject.track
    k = SIDE_INDEX[side]
    cyc = subject.cycle
    external = shank_external(result["grf"].force, result["exo"])[:, k]     # GRF and tibia strap
    tibia = subject.human.body(f"tibia_{side}")
    return _knee_axial(tr.shank_inertial[cyc, k], tr.shank_muscle_dir[cyc, k], result["recruitment"].force,
                       external, tr.xmat[cyc, tibia])


@jax.jit
def _knee_axial(shank_inertial, muscle_dir, muscle_force, external, tibia_R):
    return axial(knee_force(shank_inertial, muscle_dir, muscle_force, external), tibia_R)


def _numpy(tree):
    return jax.tree_util.tree_map(np.asarray, tree)


def run_noexo(subject, use_measured=False, force_velocity=True, recruitment="static", reserve_weight=100.0,
              knee_weight=0.0):
    grf, tau = cycle_part(subject, human_loads(subject, use_measured=use_measured))
    so = muscle_recruitment(subject, tau, force_velocity, method=recruitment, reserve_weight=reserve_weight,
                            knee_weight=knee_weight, shank_external=grf.force)
    return {"grf": grf, "tau": tau, "recruitment": so}
