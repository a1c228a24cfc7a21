"""Human pipeline timings on the embedded default running cycle (one gait cycle, dt = 1 ms).

1. HumanTrack build with MuJoCo C (per-frame mj_inverse, Jacobians, muscles) vs the same
   inverse dynamics through MJX (jit + vmap over frames), compile and run timed separately.
2. noexo GRF + inverse dynamics + static optimization over the cycle (compile vs warm).
Run: .venv/bin/python benchmarks/bench_human.py
"""
import time
import warnings

import jax
import jax.numpy as jnp

import exojax  # noqa: F401
from _timing import timed
from exojax.human.default_motion import DEFAULT_MASS_KG, default_motion
from exojax.human.model import build_human
from exojax.human.track import ID_DISABLE, build_track
from exojax.human.kinematics import to_mujoco
from exojax.human.motion import build_motion
from exojax.human.loads import human_loads
from exojax.human.subject import prepare
from exojax.muscles.recruitment import muscle_recruitment


def main():
    warnings.simplefilter("ignore")
    human = build_human(mass=DEFAULT_MASS_KG)
    table = default_motion(n_cycles=3)
    motion = build_motion(table, (0.6737, 1.3474), 12.0)
    t = motion.times(0.001)
    q = motion.evaluate(t)
    t0 = time.perf_counter()
    build_track(human, t, *q)
    c_time = time.perf_counter() - t0
    print(f"HumanTrack, MuJoCo C: {len(t)} frames in {c_time:.2f} s ({1e3 * c_time / len(t):.2f} ms/frame)")

    from exojax._mjx import mjx
    m = human.model
    saved = m.opt.disableflags
    m.opt.disableflags = saved | ID_DISABLE
    mx = mjx.put_model(m)
    m.opt.disableflags = saved
    qpos, qvel, qacc = (jnp.asarray(a) for a in to_mujoco(human, *q))

    def inv(qp, qv, qa):
        d = mjx.make_data(mx).replace(qpos=qp, qvel=qv, qacc=qa)
        return mjx.inverse(mx, d).qfrc_inverse
    batched = jax.jit(jax.vmap(inv))
    first, warm, _ = timed(batched, qpos, qvel, qacc, repeats=1)
    print(f"inverse dynamics only, MJX vmap: compile+run {first:.1f} s, warm {warm:.2f} s "
          f"({1e3 * warm / len(t):.2f} ms/frame); MuJoCo C full track is {warm / c_time:.1f}x faster")

    subject = prepare(dt=0.001)

    def noexo(tau_free):
        import dataclasses
        sub = dataclasses.replace(subject, track=dataclasses.replace(subject.track, tau_free=tau_free))
        _, tau = human_loads(sub)
        return muscle_recruitment(sub, tau).activation
    f = jax.jit(noexo)
    first, warm, _ = timed(f, jnp.asarray(subject.track.tau_free))
    print(f"noexo GRF + ID + static optimization, {len(subject.track.time)} frames: "
          f"compile+run {first:.1f} s, warm {warm:.3f} s")


if __name__ == "__main__":
    main()
