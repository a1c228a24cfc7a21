"""Start-up: `exojax run` on the default motion cold (empty compilation cache) and on its second
run (warm persistent cache), each a fresh process; then the four cases in one process, warm.

Usage: python benchmarks/bench_startup.py   (targets: second run <= 10 s, warm <= 0.5 s, cold <= 30 s)
"""
import os
import subprocess
import sys
import tempfile
import time
import warnings

WARM_REPEATS = 7   # the warm time varies most between runs: its median and range are printed


def run_cli(cache, out):
    """Wall time of one `exojax run`, and when (s from the start) each progress line came."""
    env = dict(os.environ, EXOJAX_JAX_CACHE=cache)
    t = time.perf_counter()
    p = subprocess.Popen([sys.executable, "-m", "exojax.cli", "run", "--out", out], env=env,
                         stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    marks = [(time.perf_counter() - t, line.strip()) for line in p.stderr if line.startswith("exojax: ")
             and "warning" not in line]
    if p.wait():
        raise SystemExit(f"exojax run failed: {marks[-1:]}")
    return time.perf_counter() - t, marks


def phases(wall, marks):
    """Time between progress lines: what each phase of the run cost."""
    rows, prev, label = [], 0.0, "start-up (interpreter, imports, options)"
    for at, line in marks + [(wall, "exit")]:
        rows.append(f"  {at - prev:5.1f} s  {label}")
        prev, label = at, line[len("exojax: "):] if line.startswith("exojax: ") else line
    return "\n".join(rows)


def in_process_warm():
    from exojax.exo.design import default_design
    from exojax.studies import CASES
    from exojax.studies.study import Study, prepare_subject
    design = default_design()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        study = Study(prepare_subject(design=design), 0.001)    # as exojax run: --lead-in auto
    study.run_cases(CASES, design)
    times = []
    for _ in range(WARM_REPEATS):
        t = time.perf_counter()
        study.run_cases(CASES, design)
        times.append(time.perf_counter() - t)
    return sorted(times)


def main():
    with tempfile.TemporaryDirectory() as tmp:
        cache = os.path.join(tmp, "cache")
        cold, cold_marks = run_cli(cache, os.path.join(tmp, "r1"))
        second, second_marks = run_cli(cache, os.path.join(tmp, "r2"))
    warm = in_process_warm()
    print(f"exojax run, default motion, four cases: cold {cold:.1f} s (target <= 30), "
          f"second run {second:.1f} s (target <= 10); cold/second {cold / second:.1f}x")
    print("cold run, by phase:\n" + phases(cold, cold_marks))
    print("second run, by phase:\n" + phases(second, second_marks))
    print(f"four cases in one process, warm: median {warm[len(warm) // 2]:.2f} s of {len(warm)} "
          f"(target <= 0.5; {warm[0]:.2f}-{warm[-1]:.2f} s)")


if __name__ == "__main__":
    main()
