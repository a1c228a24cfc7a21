"""Work kept across processes (exojax.stored): a stored function gives the plain jit's values,
loads instead of tracing when its program is on disk, re-traces when what it closes over changes
or the file is corrupt, and stays a plain jit under grad and vmap; stored arrays round-trip."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from exojax import stored


@pytest.fixture
def root(tmp_path, monkeypatch):
    monkeypatch.setattr(stored, "ROOT", str(tmp_path))
    return tmp_path


def _counted(scale):
    traces = []

    def f(x, y, n=2):
        traces.append(1)   # runs once per trace
        return {"a": jnp.sin(x) * scale + y ** n, "b": (x.sum(), y)}
    return f, traces


def test_values_and_loading_instead_of_tracing(root):
    x, y = jnp.linspace(0.0, 1.0, 5), jnp.arange(5.0)
    f, traces = _counted(np.array([2.0]))
    s = stored.stored_jit(f, "f", closure=np.array([2.0]), static_argnames=("n",))
    out = s(x, y, n=3)
    ref = jax.jit(f, static_argnames=("n",))(x, y, n=3)
    assert jax.tree_util.tree_all(jax.tree_util.tree_map(lambda a, b: bool(jnp.array_equal(a, b)), out, ref))
    n_traced = len(traces)
    # the static argument by position is the same call (muscle_recruitment passes it so)
    assert float(jnp.max(jnp.abs(s(x, y, 3)["a"] - ref["a"]))) == 0.0 and len(traces) == n_traced
    assert len(list((root / "exojax-exported").glob("f-*.bin"))) == 1
    # a new object (as in a new process) with the same closure: loaded, not traced
    g, traces2 = _counted(np.array([2.0]))
    out2 = stored.stored_jit(g, "f", closure=np.array([2.0]), static_argnames=("n",))(x, y, n=3)
    assert traces2 == [] and float(jnp.max(jnp.abs(out2["a"] - ref["a"]))) == 0.0
    # another static argument, another closure: traced again
    stored.stored_jit(g, "f", closure=np.array([2.0]), static_argnames=("n",))(x, y, n=2)
    assert len(traces2) >= 1
    h, traces3 = _counted(np.array([5.0]))
    out3 = stored.stored_jit(h, "f", closure=np.array([5.0]), static_argnames=("n",))(x, y, n=3)
    assert traces3 and np.allclose(out3["a"], 5.0 * jnp.sin(x) + y ** 3)
    assert n_traced >= 1


def test_corrupt_file_is_traced_again(root):
    x = jnp.ones(3)
    f, _ = _counted(1.0)
    stored.stored_jit(f, "c")(x, x)
    (path,) = (root / "exojax-exported").glob("c-*.bin")
    path.write_bytes(b"not a program")
    g, traces = _counted(1.0)
    out = stored.stored_jit(g, "c")(x, x)
    assert traces and np.allclose(out["a"], jnp.sin(x) + 1.0)
    assert stored.export.deserialize(bytearray(path.read_bytes())) is not None   # replaced


def test_transformations_use_the_plain_jit(root):
    x = jnp.linspace(0.0, 1.0, 4)
    f, _ = _counted(3.0)
    s = stored.stored_jit(f, "t")
    grad = jax.grad(lambda v: s(v, v)["a"].sum())(x)
    np.testing.assert_allclose(grad, 3.0 * jnp.cos(x) + 2 * x, rtol=1e-12)
    batched = jax.vmap(lambda v: s(v, v)["b"][0])(jnp.stack([x, 2 * x]))
    np.testing.assert_allclose(batched, [x.sum(), 2 * x.sum()], rtol=1e-12)
    assert not (root / "exojax-exported").exists()    # nothing exported under a transformation


def test_fingerprint_ignores_addresses_not_contents():
    a = {"k": np.arange(3.0), "m": (1, 2.5)}
    assert stored.fingerprint(a) == stored.fingerprint({"k": np.arange(3.0), "m": (1, 2.5)})
    assert stored.fingerprint(a) != stored.fingerprint({"k": np.array([0.0, 1.0, 2.0 + 1e-9]), "m": (1, 2.5)})
    assert stored.fingerprint(a) != stored.fingerprint({"k": np.arange(3.0), "m": (1, 2.0)})


def test_stored_arrays_round_trip_and_bounded(root, monkeypatch):
    monkeypatch.setattr(stored, "KEEP_ARRAYS", 2)
    calls = []

    def compute(v):
        calls.append(v)
        return {"x": np.full((3, 2), v), "t": np.arange(4)}
    first = stored.stored_arrays("arr", "k1", lambda: compute(1.0))
    again = stored.stored_arrays("arr", "k1", lambda: compute(1.0))
    assert calls == [1.0] and np.array_equal(first["x"], again["x"]) and again["t"].dtype == np.arange(4).dtype
    for k in ("k2", "k3"):
        stored.stored_arrays("arr", k, lambda: compute(2.0))
    assert len(list((root / "exojax-arrays").glob("arr-*.npz"))) == 2
