"""The benchmark suite, one command: writes benchmarks/RESULTS.md (every ratio within this run).

Sections: designs/s against the batch size with and without muscle recruitment; per-step time;
memory per design; cold compile against a warm persistent cache; gradient/forward ratio; noexo
GRF + ID + static optimization against OpenSim 4.6 (when ``opensim`` imports); the hybrid step
against the naive full-model ``mjx.forward``; the static optimization solver alone
(bench_recruitment.py). All on the embedded default running cycle, MAC, dt = 1 ms.

    .venv/bin/python benchmarks/run_all.py [--batches 1,16,64,256] [--quick]
"""
from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import exojax  # noqa: E402,F401
from _timing import timed  # noqa: E402


class Report:
    """Markdown lines, rewritten to RESULTS.md after every section (a crash keeps what ran)."""

    def __init__(self, path, header):
        self.path, self.lines = Path(path), list(header)

    def add(self, *lines):
        for line in lines:
            print(line, flush=True)
        self.lines += list(lines)
        self.path.write_text("\n".join(self.lines) + "\n")


def compiled(fn, *args):
    """(compile_s, compiled): lower + compile timed on their own."""
    t = time.perf_counter()
    c = jax.jit(fn).lower(*args).compile()
    return time.perf_counter() - t, c


def warm_time(c, *args, repeats=1):
    jax.block_until_ready(c(*args))           # first run (allocations)
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(c(*args))
        best = min(best, time.perf_counter() - t)
    return best


def per_design_mb(c, n):
    m = c.memory_analysis()
    return float("nan") if m is None else (m.temp_size_in_bytes + m.output_size_in_bytes) / n / 1e6


def section_throughput(rep, study, batches, so_batches):
    from exojax.exo.design import default_design
    from exojax.studies.sweep import design_batch
    base = default_design()
    rng = np.random.default_rng(0)
    names = ["strap.femur.k.0", "geometry.femur_length"]
    T, Tc = len(study.subject.track.time), len(study.subject.cycle_time)
    rep.add("## Designs per second against the batch size (MAC, one gait cycle + 1 s lead-in)", "",
            f"{T} simulated steps per design; recruitment (static optimization, 80 muscles) on the {Tc} "
            "frames of the reported cycle. `jit(vmap(...))` over designs; warm = second call.", "",
            "| batch | recruitment | compile s | warm s | designs/s | memory / design (MB) |",
            "|---|---|---|---|---|---|")
    rates = {}
    for with_so in (False, True):
        for n in (so_batches if with_so else batches):
            vals = np.stack([rng.uniform(8e4, 3.2e5, n), rng.uniform(-0.02, 0.02, n)], 1)
            stack = design_batch(base, names, vals)
            if with_so:
                f = jax.vmap(lambda d: study.run("mac", d)["recruitment"].activation.max(0))
            else:
                f = jax.vmap(lambda d: study.simulator("mac")(d, study.inputs).tau.max(0))
            tc, c = compiled(f, stack)
            w = warm_time(c, stack)
            rates[(with_so, n)] = n / w
            rep.add(f"| {n} | {'yes' if with_so else 'no'} | {tc:.1f} | {w:.2f} | {n / w:.2f} | "
                    f"{per_design_mb(c, n):.1f} |")
    rep.add("")
    return rates


def section_step(rep, study):
    from exojax.exo.design import default_design
    T = len(study.subject.track.time)
    f = jax.jit(lambda d: study.simulator("mac")(d, study.inputs).tau)
    first, warm, _ = timed(f, default_design())
    rep.add("## Per-step time (one MAC design)", "",
            f"compile + first run {first:.1f} s; warm {warm:.3f} s for {T} steps = **{1e6 * warm / T:.0f} us/step**.",
            "")
    return warm / T


def section_cache(rep):
    """Compile the one-design MAC simulation in fresh processes: empty cache, then the filled one."""
    code = ("import time,warnings,jax;warnings.simplefilter('ignore');import exojax;"
            "from exojax.exo.design import default_design;from exojax.human.subject import prepare;"
            "from exojax.studies.study import Study;s=Study(prepare(dt=0.001,lead_in=1.0),0.001);"
            "t=time.perf_counter();f=jax.jit(lambda d:s.simulator('mac')(d,s.inputs).tau);"
            "jax.block_until_ready(f(default_design()));print(time.perf_counter()-t)")
    times = []
    with tempfile.TemporaryDirectory(prefix="exojax_bench_cache_") as cache:
        env = {**os.environ, "EXOJAX_JAX_CACHE": cache}
        for _ in range(2):
            r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
            times.append(float(r.stdout.strip().splitlines()[-1]))
    rep.add("## Cold compile against a warm persistent cache (one MAC design, fresh process each)", "",
            f"trace + compile + first run: empty cache {times[0]:.1f} s, filled cache {times[1]:.1f} s "
            f"(**{times[0] / times[1]:.1f}x**; tracing is not cached).", "")
    return times


def section_gradient(rep, study_short):
    from exojax.exo.design import default_design
    from exojax.studies.objectives import activation_objective
    f = activation_objective(study_short, "mac")
    d = default_design()
    tf, cf = compiled(f, d)
    tg, cg = compiled(jax.grad(f), d)
    wf, wg = warm_time(cf, d, repeats=2), warm_time(cg, d, repeats=2)
    T = len(study_short.subject.track.time)
    rep.add("## Gradient / forward (smooth peak activation objective, all design parameters)", "",
            f"{T} steps (dt {study_short.dt * 1e3:.0f} ms, 0.2 s lead-in) + recruitment: forward compile {tf:.1f} s, "
            f"warm {wf:.3f} s; `jax.grad` compile {tg:.1f} s, warm {wg:.3f} s: **gradient / forward = "
            f"{wg / wf:.1f}**.", "")
    return wg / wf


def section_noexo(rep, subject):
    from exojax.human.loads import human_loads
    from exojax.human.subject import cycle_part
    from exojax.muscles.recruitment import muscle_recruitment

    def noexo():
        grf, tau = cycle_part(subject, human_loads(subject))
        return muscle_recruitment(subject, tau).activation
    first, warm, _ = timed(jax.jit(noexo))
    lines = [f"exojax, default cycle ({len(subject.cycle_time)} frames): compile + run {first:.1f} s, "
             f"warm **{warm:.3f} s**."]
    try:
        import opensim  # noqa: F401
        lines.append("`opensim` imports, but the OpenSim ID + SO timing on the shared trial is not scripted "
                     "yet: no ratio.")
    except ImportError:
        lines.append("OpenSim 4.6 comparison skipped: `opensim` is not importable in this environment "
                     "(it is not a dependency; `pip install opensim` into a separate venv to run it).")
    rep.add("## noexo GRF + inverse dynamics + static optimization, one gait cycle", "", *lines, "")
    return warm


def section_naive(rep, study, per_step, steps):
    from bench_exo import naive
    rows = []
    for minimal, label in ((False, "as built"), (True, "constraints off")):
        try:
            fn, state, _ = naive(study, steps, minimal)
            first, warm, _ = timed(fn, state, repeats=1)
        except Exception as e:   # MJX may not support every feature of the full model
            rows.append(f"| {label} | not available ({type(e).__name__}) | | |")
            continue
        rows.append(f"| {label} | {first:.1f} | {1e6 * warm / steps:.0f} | **{warm / steps / per_step:.0f}x** |")
    rep.add("## Hybrid step against the naive full-model `mjx.forward` (per design, unbatched)", "",
            f"Naive: the coupled human + exo model through `mjx.forward` every step, {steps} steps timed; "
            f"hybrid: {1e6 * per_step:.0f} us/step (section above).", "",
            "| naive model | compile s | us/step | naive / hybrid |", "|---|---|---|---|", *rows, "")


def section_recruitment(rep):
    r = subprocess.run([sys.executable, str(HERE / "bench_recruitment.py")], capture_output=True, text=True,
                       cwd=HERE)
    rep.add("## Static optimization alone (`bench_recruitment.py`, synthetic frames, empty cache)", "", "```",
            *(r.stdout.strip().splitlines() or [f"failed: {r.stderr.strip().splitlines()[-1:]}"]), "```", "")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", default="1,16,64,256", help="batch sizes without recruitment")
    ap.add_argument("--so-batches", default="1,16,64,256", help="batch sizes with recruitment")
    ap.add_argument("--naive-steps", type=int, default=100)
    ap.add_argument("--out", type=Path, default=HERE / "RESULTS.md")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from exojax.human.subject import prepare
    from exojax.studies.study import Study
    t0 = time.perf_counter()
    header = ["# Benchmark results", "",
              f"`benchmarks/run_all.py` ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}): "
              f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPU cores, JAX {jax.__version__} "
              f"({jax.default_backend()}), float64. Compile and warm times are separate; every ratio "
              "is within this run. The machine may be shared: absolute times are upper bounds.", ""]
    rep = Report(args.out, header)
    sub = prepare(dt=0.001, lead_in=1.0)
    study = Study(sub, 0.001)
    ints = lambda s: [int(v) for v in s.split(",") if v]  # noqa: E731

    def section(fn, *a):
        try:
            return fn(rep, *a)
        except Exception as e:   # one failing section must not lose the others
            rep.add(f"## {fn.__name__}: failed ({type(e).__name__}: {' '.join(str(e).split())[:200]})", "")
    rates = section(section_throughput, study, ints(args.batches), ints(args.so_batches)) or {}
    per_step = section(section_step, study)
    if per_step:
        section(section_naive, study, per_step, args.naive_steps)
    section(section_noexo, prepare(dt=0.001))
    section(section_cache)
    section(section_gradient, Study(prepare(dt=0.002, lead_in=0.2), 0.002))
    section(section_recruitment)
    best = max([v for (so, _), v in rates.items() if so] or [float("nan")])
    rep.add("## Headline", "",
            f"- MAC with recruitment: best {best:.2f} designs/s -> 1,000 designs in {1000 / best:.0f} s "
            "(target: <= 100 s, >= 10 designs/s).",
            f"- suite wall time {time.perf_counter() - t0:.0f} s; peak RSS "
            f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6:.1f} GB.")


if __name__ == "__main__":
    main()
