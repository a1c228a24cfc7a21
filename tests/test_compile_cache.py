"""A second process reuses the first one's compiled functions (JAX's persistent cache)."""
import os
import re
import subprocess
import sys


def _run(tmp_path, cache):
    env = dict(os.environ, EXOJAX_JAX_CACHE=str(cache), JAX_DEBUG_LOG_MODULES="jax._src.compiler")
    out = tmp_path / f"out{len(list(tmp_path.iterdir()))}"
    p = subprocess.run([sys.executable, "-m", "exojax.cli", "run", "--case", "noexo", "--dt", "0.004",
                        "--out", str(out)], env=env, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr[-2000:]
    return (len(re.findall(r"PERSISTENT COMPILATION CACHE MISS", p.stderr)),
            len(re.findall(r"Persistent compilation cache hit", p.stderr)))


def test_second_run_hits_the_cache(tmp_path):
    cache = tmp_path / "cache"
    miss1, hit1 = _run(tmp_path, cache)
    miss2, hit2 = _run(tmp_path, cache)
    assert miss1 > 10                  # the first run compiles (and the log is being read)
    assert miss2 == 0 and hit2 >= miss1, (miss1, hit1, miss2, hit2)
