"""``exojax bench``: the benchmark suite (benchmarks/run_all.py) -> benchmarks/RESULTS.md."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from exojax.cli import names
from exojax.errors import InputError

SUITE = Path(__file__).resolve().parents[2] / "benchmarks" / "run_all.py"
SECTIONS = ("throughput", "step", "naive", "noexo", "cache", "gradient", "recruitment")


def add_arguments(p):
    p.add_argument("--batches", default="1,16,64,256", help="batch sizes without recruitment")
    p.add_argument("--so-batches", default="1,16,64,256", help="batch sizes with recruitment")
    p.add_argument("--out", type=Path, help="results file (default benchmarks/RESULTS.md)")
    p.add_argument("--opensim-python", type=Path, help="an interpreter with opensim 4.6, for the OpenSim "
                                                       "comparison (opensim is not an exojax dependency)")
    p.add_argument("--sections", help=f"comma-separated subset of the sections ({', '.join(SECTIONS)}; default all)")


def _sizes(text, where):
    try:
        sizes = [int(v) for v in text.split(",")]
    except ValueError:
        raise InputError(where, f"'{text}' is not a comma-separated list of batch sizes") from None
    if not sizes or min(sizes) <= 0:
        raise InputError(where, f"batch sizes must be positive, got '{text}'")
    return text


def _sections(text):
    chosen = names(text, "--sections")
    unknown = [v for v in chosen if v not in SECTIONS]
    if unknown:
        raise InputError("--sections", f"unknown section '{unknown[0]}' (choose from {', '.join(SECTIONS)})")
    return ",".join(chosen)


def _check_out(path):
    """The results file: not a directory, in a directory that exists or can be created."""
    from exojax.io.outputs import check_output_dir
    if path.is_dir():
        raise InputError(path, "results file names a directory")
    try:
        check_output_dir(path.parent)
    except InputError as e:
        raise InputError(path, f"cannot write the results file: {e.source}: {e.problem}") from None


def main(args):
    if not SUITE.is_file():
        raise InputError(SUITE, "benchmark suite not found (exojax bench runs from a source checkout)")
    for opt in ("motion", "grf", "model", "design", "mass"):
        if getattr(args, opt) is not None:
            raise InputError(f"--{opt}", "the benchmark suite runs on the embedded default cycle and paper design")
    cmd = [sys.executable, str(SUITE), "--batches", _sizes(args.batches, "--batches"),
           "--so-batches", _sizes(args.so_batches, "--so-batches")]
    if args.out is not None:
        _check_out(args.out)
        cmd += ["--out", str(args.out.resolve())]
    if args.opensim_python is not None:
        if not args.opensim_python.is_file():
            raise InputError(args.opensim_python, "interpreter not found")
        cmd += ["--opensim-python", str(args.opensim_python)]
    if args.sections is not None:
        cmd += ["--sections", _sections(args.sections)]
    rc = subprocess.run(cmd, cwd=SUITE.parent, check=False).returncode
    if rc:
        raise RuntimeError(f"benchmarks/run_all.py exited with status {rc}")
