"""A second process reuses the first one's work: JAX's persistent cache for the XLA compiles,
exojax.stored for the traced programs (the hybrid simulation, recruitment) and the HumanTrack."""
import os
import re
import subprocess
import sys


def _run(tmp_path, cache):
    env = dict(os.environ, EXOJAX_JAX_CACHE=str(cache), JAX_DEBUG_LOG_MODULES="jax._src.compiler",
               JAX_LOG_COMPILES="1")
    out = tmp_path / f"out{len(list(tmp_path.iterdir()))}"
    p = subprocess.run([sys.executable, "-m", "exojax.cli", "run", "--case", "noexo", "--case", "passive",
                        "--dt", "0.002", "--out", str(out)], env=env, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr[-2000:]
    traced = [float(t) for t in re.findall(r"Finished tracing \S+ for jit in ([0-9.]+) sec", p.stderr)]
    return (len(re.findall(r"PERSISTENT COMPILATION CACHE MISS", p.stderr)),
            len(re.findall(r"Persistent compilation cache hit", p.stderr)), sum(traced), out)


def test_second_run_hits_the_cache_and_traces_nothing_big(tmp_path):
    cache = tmp_path / "cache"
    miss1, hit1, traced1, out1 = _run(tmp_path, cache)
    miss2, hit2, traced2, out2 = _run(tmp_path, cache)
    assert miss1 > 10 and traced1 > 1.0      # the first run compiles and traces (the log is read)
    assert miss2 == 0 and hit2 >= miss1, (miss1, hit1, miss2, hit2)
    # measured: 2.3 s of tracing in the first run, 0.06 s in the second (eager ops only)
    assert traced2 < 0.1 * traced1, (traced1, traced2)
    assert {p.name.split("-")[0] for p in (cache / "exojax-exported").iterdir()} >= {"simulate", "static_recruitment"}
    assert len(list((cache / "exojax-arrays").glob("track-*.npz"))) == 1
    assert (out1 / "passive_exo.sto").read_bytes() == (out2 / "passive_exo.sto").read_bytes()
