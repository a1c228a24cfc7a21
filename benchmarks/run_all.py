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
import json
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

import jax
import numpy as np
from _timing import interleaved, timed

import exojax  # noqa: F401
from exojax.cli.bench import SECTIONS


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
    """(wall s, process CPU s) of the fastest warm call."""
    jax.block_until_ready(c(*args))           # first run (allocations)
    best = (float("inf"), float("inf"))
    for _ in range(repeats):
        t, cpu = time.perf_counter(), time.process_time()
        jax.block_until_ready(c(*args))
        best = min(best, (time.perf_counter() - t, time.process_time() - cpu))
    return best


def per_design_mb(c, n):
    m = c.memory_analysis()
    return float("nan") if m is None else (m.temp_size_in_bytes + m.output_size_in_bytes) / n / 1e6


def section_throughput(rep, engine, batches, so_batches):
    """Without recruitment: the simulation alone (peak torques out); with: what ``exojax sweep``
    compiles per chunk (simulation, recruitment, knee JRF, comfort limits; full time series out)."""
    from exojax.studies.sweep import design_batch
    study, base = engine.study, engine.base
    rng = np.random.default_rng(0)
    names = ["strap.femur.k.0", "geometry.femur_length"]
    T, Tc = len(study.subject.track.time), len(study.subject.cycle_time)
    lead = study.subject.n_lead * study.dt
    rep.add(f"## Designs per second against the batch size (MAC, one gait cycle + {lead:.2f} s lead-in)", "",
            f"{T} simulated steps per design; recruitment (static optimization, 80 muscles) on the {Tc} "
            "frames of the reported cycle. `jit(vmap(...))` over designs; warm = second call. CPU s: "
            "this process's CPU time in the warm call; on a shared machine designs/s (wall) understates "
            "what free cores give; n / (CPU s / cores) is the rate if the work spread over all cores "
            "undisturbed (an upper bound).", "",
            "| batch | recruitment | compile s | warm s (wall) | CPU s | designs/s (wall) | "
            f"designs/s, {os.cpu_count()} free cores (bound) | memory / design (MB) |",
            "|---|---|---|---|---|---|---|---|")
    rates = {}
    sim = jax.vmap(lambda d: study.simulator("mac")(d, study.inputs).tau.max(0))
    for with_so in (False, True):
        for n in (so_batches if with_so else batches):
            vals = np.stack([rng.uniform(8e4, 3.2e5, n), rng.uniform(-0.02, 0.02, n)], 1)
            stack = design_batch(base, names, vals)
            t = time.perf_counter()
            c = engine.batched("mac", n) if with_so else jax.jit(sim).lower(stack).compile()
            tc = time.perf_counter() - t
            w, cpu = warm_time(c, stack)
            free = n / (cpu / os.cpu_count())
            rates[(with_so, n)] = (n / w, free)
            rep.add(f"| {n} | {'yes' if with_so else 'no'} | {tc:.1f} | {w:.2f} | {cpu:.2f} | {n / w:.2f} | "
                    f"{free:.2f} | {per_design_mb(c, n):.1f} |")
    rep.add("")
    return rates


def section_step(rep, study):
    from exojax.exo.design import default_design
    T = len(study.subject.track.time)
    f = jax.jit(lambda d: study.simulator("mac")(d, study.inputs).tau)
    first, warm, _ = timed(f, default_design())
    rep.add("## Per-step time (one MAC design, unbatched)", "",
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
    from exojax.studies.objectives import design_objective
    obj = design_objective(study_short, "mac", "peak")

    def f(d):
        return obj(d)[0]
    d = default_design()
    tf, cf = compiled(f, d)
    tg, cg = compiled(jax.grad(f), d)
    wf, wg = interleaved([cf, cg], d, rounds=5)
    T = len(study_short.subject.track.time)
    rep.add("## Gradient / forward (exojax optimize's peak objective, all design parameters)", "",
            f"{T} steps (dt {study_short.dt * 1e3:.0f} ms, 0.2 s lead-in) + recruitment: forward compile {tf:.1f} s, "
            f"warm {wf:.3f} s; `jax.grad` compile {tg:.1f} s, warm {wg:.3f} s: **gradient / forward = "
            f"{wg / wf:.1f}**.", "")
    return wg / wf


def section_noexo(rep, opensim_python):
    """noexo on the shared trial with measured GRF (OpenSim's inputs), exojax against OpenSim."""
    from exojax.human.loads import human_loads
    from exojax.human.subject import cycle_part, prepare
    from exojax.muscles.recruitment import muscle_recruitment
    data = HERE.parents[1] / "shared" / "data" / "hamner2013" / "subject19"
    title = "## noexo GRF + inverse dynamics + static optimization, one gait cycle: exojax vs OpenSim 4.6"
    if not data.is_dir():
        rep.add(title, "", f"skipped: shared data absent ({data}).", "")
        return
    rows = []
    for dt in (1 / 120, 0.001):
        t = time.perf_counter()
        sub = prepare(data / "IK" / "run400_ik.mot", data / "ID" / "run400_grf.mot", None,
                      data / "Models" / "final.osim", 12.0, dt)
        prep = time.perf_counter() - t

        def noexo(sub=sub):
            _, tau = cycle_part(sub, human_loads(sub, use_measured=True))
            return muscle_recruitment(sub, tau).activation
        first, warm, _ = timed(jax.jit(noexo))
        rows.append((dt, len(sub.cycle_time), prep, first, warm))
    t0, t1 = sub.motion.cycle
    lines = [("Subject 19, run400, measured GRF, 12 Hz low-pass, gait cycle "
              f"{t0:.3f}-{t1:.3f} s. exojax: prepare = HumanTrack with MuJoCo C (inverse dynamics of the "
              "motion, Jacobians, muscle paths and capacities), then GRF + ID + SO jitted."), "",
             "| | frames | prepare s | compile + first s | warm s |", "|---|---|---|---|---|"]
    lines += [f"| exojax, dt {1e3 * dt:.2f} ms | {n} | {p:.1f} | {f:.1f} | {w:.3f} |" for dt, n, p, f, w in rows]
    py = sys.executable if _has_opensim(sys.executable) else opensim_python
    if py is None or not _has_opensim(py):
        lines += ["", ("OpenSim comparison skipped: `opensim` is not importable here (not an exojax "
                       "dependency); `--opensim-python PY` names an interpreter that has it.")]
    else:
        with tempfile.TemporaryDirectory(prefix="exojax_bench_osim_") as work:
            r = subprocess.run([py, str(HERE / "bench_opensim.py"), f"{t0}", f"{t1}", work],
                               capture_output=True, text=True, check=False)
        try:
            o = json.loads(r.stdout.strip().splitlines()[-1])
        except (IndexError, ValueError):
            lines += ["", f"OpenSim run failed: {' '.join(r.stderr.split())[-300:]}"]
        else:
            ex = rows[0]
            total = o["id_s"] + o["so_s"]
            lines += [(f"| OpenSim {o['opensim']} ID + SO | {o['frames']} | | | {o['id_s']:.1f} + "
                       f"{o['so_s']:.1f} (CPU {o['id_cpu_s']:.1f} + {o['so_cpu_s']:.1f}) |"), "",
                      (f"Same frames (120 Hz): OpenSim ID + SO {total:.1f} s vs exojax prepare + warm "
                       f"{ex[2] + ex[4]:.1f} s (**{total / (ex[2] + ex[4]):.0f}x**) or prepare + compile + "
                       f"first {ex[2] + ex[3]:.1f} s ({total / (ex[2] + ex[3]):.1f}x).")]
    rep.add(title, "", *lines, "")


def _has_opensim(py):
    return subprocess.run([py, "-c", "import opensim"], capture_output=True, check=False).returncode == 0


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
                       cwd=HERE, check=False)
    rep.add("## Static optimization alone (`bench_recruitment.py`, synthetic frames, empty cache)", "", "```",
            *(r.stdout.strip().splitlines() or [f"failed: {r.stderr.strip().splitlines()[-1:]}"]), "```", "")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", default="1,16,64,256", help="batch sizes without recruitment")
    ap.add_argument("--so-batches", default="1,16,64,256", help="batch sizes with recruitment")
    ap.add_argument("--naive-steps", type=int, default=100)
    ap.add_argument("--out", type=Path, default=HERE / "RESULTS.md")
    ap.add_argument("--opensim-python", help="interpreter with opensim for the OpenSim comparison")
    ap.add_argument("--sections", default=",".join(SECTIONS), help="comma-separated subset of the sections")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from exojax.human.subject import prepare
    from exojax.studies.study import Study
    t0 = time.perf_counter()
    header = ["# Benchmark results", "", (
              f"`benchmarks/run_all.py` ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}): "
              f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPU cores, JAX {jax.__version__} "
              f"({jax.default_backend()}), float64. Compile and warm times are separate; every ratio "
              "is within this run. The machine may be shared: absolute times are upper bounds "
              f"(load average at the start: {os.getloadavg()[0]:.1f})."), ""]
    rep = Report(args.out, header)
    from exojax.studies.sweep import Engine, Setup
    engine = Engine(Setup())                 # exojax sweep's defaults: dt 1 ms, lead-in auto
    study = engine.study
    ints = lambda s: [int(v) for v in s.split(",") if v]

    chosen = set(args.sections.split(","))

    def section(fn, *a):
        if fn.__name__.removeprefix("section_") not in chosen:
            return None
        try:
            return fn(rep, *a)
        except Exception as e:   # one failing section must not lose the others
            rep.add(f"## {fn.__name__}: failed ({type(e).__name__}: {' '.join(str(e).split())[:200]})", "")
    rates = section(section_throughput, engine, ints(args.batches), ints(args.so_batches)) or {}
    per_step = section(section_step, study)
    if per_step:
        section(section_naive, study, per_step, args.naive_steps)
    section(section_noexo, args.opensim_python)
    section(section_cache)
    if "gradient" in chosen:
        section(section_gradient, Study(prepare(dt=0.002, lead_in=0.2), 0.002))
    section(section_recruitment)
    so = [v for (with_so, _), v in rates.items() if with_so]
    if so:
        wall, free = max(v[0] for v in so), max(v[1] for v in so)
        rep.add("## Headline", "",
                f"- MAC with recruitment: best {wall:.2f} designs/s wall ({free:.2f} CPU-bound on free cores) "
                f"-> 1,000 designs in {1000 / wall:.0f} s ({1000 / free:.0f} s); target <= 100 s (>= 10 designs/s).")
    skipped = [s for s in SECTIONS if s not in chosen]
    rep.add(f"- sections not run this time: {', '.join(skipped) or 'none'}; suite wall time "
            f"{time.perf_counter() - t0:.0f} s; load average at the end {os.getloadavg()[0]:.1f}; peak RSS "
            f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6:.1f} GB.")


if __name__ == "__main__":
    main()
