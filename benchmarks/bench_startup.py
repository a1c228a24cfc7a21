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


def run_cli(cache, out):
    env = dict(os.environ, EXOJAX_JAX_CACHE=cache)
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "exojax.cli", "run", "--out", out], env=env, check=True,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


def in_process_warm():
    from exojax.exo.design import default_design
    from exojax.human.subject import prepare
    from exojax.studies import CASES
    from exojax.studies.study import Study
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        study = Study(prepare(lead_in=1.0), 0.001)
    design = default_design()
    for c in CASES:
        study.run(c, design)
    t = time.perf_counter()
    for c in CASES:
        study.run(c, design)
    return time.perf_counter() - t


def main():
    with tempfile.TemporaryDirectory() as tmp:
        cache = os.path.join(tmp, "cache")
        cold = run_cli(cache, os.path.join(tmp, "r1"))
        second = run_cli(cache, os.path.join(tmp, "r2"))
    warm = in_process_warm()
    print(f"exojax run, default motion, four cases: cold {cold:.1f} s (target <= 30), "
          f"second run {second:.1f} s (target <= 10); cold/second {cold / second:.1f}x")
    print(f"four cases in one process, warm: {warm:.2f} s (target <= 0.5)")


if __name__ == "__main__":
    main()
