"""exojax: differentiable human-in-the-loop exoskeleton simulation (JAX + MuJoCo)."""
import os

import jax

# Biomechanics cross-checks against MuJoCo C need double precision.
jax.config.update("jax_enable_x64", True)
_cache = os.environ.get("EXOJAX_JAX_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "exojax", "jax"))
jax.config.update("jax_compilation_cache_dir", _cache)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)   # cache every compile

__version__ = "0.1.0"


def optimize(*args, **kwargs):
    """Design optimization, as ``exojax optimize`` (see ``exojax.cli.optimize.optimize``); imported
    on first use so ``import exojax`` stays light."""
    from exojax.cli.optimize import optimize as _optimize
    return _optimize(*args, **kwargs)
