"""mujoco.mjx, imported without its "Failed to import warp" notices (we use the JAX backend)."""
import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401
