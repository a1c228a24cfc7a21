"""Work kept across processes: jitted functions' traced programs (jax.export) and arrays.

JAX's persistent cache spares a second process the XLA compiles, but not the Python tracing and
lowering of every jitted function (2-4 s for each hybrid simulation). ``stored_jit`` keeps the
lowered StableHLO (``jax.export``, serialized) beside the compilation cache, keyed on the
exojax source, the jax and mujoco versions, the constants the function closes over and the
argument shapes; a later process deserializes it instead of tracing, and its compile hits the
persistent cache. Calls inside a transformation (grad, vmap, an outer jit) use the plain jit.
``stored_arrays`` does the same for host-side results (the HumanTrack, ~2 s to build).
"""
from __future__ import annotations

import hashlib
import inspect
import io
import os
import re
import tempfile
import threading
from pathlib import Path

import jax
import numpy as np
from jax import export

_code_hash = None


def _source_hash():
    """The package's source and the versions that shape a traced program."""
    global _code_hash
    if _code_hash is None:
        import jaxlib
        import mujoco
        h = hashlib.sha256(f"{jax.__version__} {jaxlib.__version__} {mujoco.__version__}".encode())
        root = Path(__file__).parent
        for p in sorted(root.rglob("*.py")):
            h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes())
        _code_hash = h.hexdigest()
    return _code_hash


def fingerprint(*trees):
    """Hash of pytrees' structure and array contents (object addresses in the structure ignored)."""
    h = hashlib.sha256()
    for tree in trees:
        leaves, treedef = jax.tree_util.tree_flatten(tree)
        h.update(_text(treedef).encode())
        for x in leaves:
            a = np.asarray(x)
            h.update(f"{a.dtype}{a.shape}".encode() + a.tobytes())
    return h.hexdigest()


def _text(treedef):
    return re.sub(r" at 0x[0-9a-f]+", "", str(treedef))


def serializable(cls):
    """Class decorator: a NamedTuple that a stored function takes or returns."""
    export.register_namedtuple_serialization(cls, serialized_name=f"{cls.__module__}.{cls.__qualname__}")
    return cls


KEEP_ARRAYS = 6   # most recently used stored_arrays entries kept per name (a default track: 90 MB)
ROOT = None        # where stored work goes; None: beside JAX's compilation cache


def _directory(kind="exojax-exported"):
    d = ROOT or jax.config.jax_compilation_cache_dir
    return Path(d) / kind if d else None


def stored_arrays(name, key, compute):
    """compute() -> dict of numpy arrays, kept on disk under (name, key, the source) for the next
    process; a missing, corrupt or unwritable store only costs the computation."""
    directory = _directory("exojax-arrays")
    if directory is None:
        return compute()
    path = directory / f"{name}-{hashlib.sha256(f'{_source_hash()} {key}'.encode()).hexdigest()[:32]}.npz"
    if path.is_file():
        try:
            with np.load(path, allow_pickle=False) as f:
                arrays = {k: f[k] for k in f.files}
            os.utime(path)   # recently used: kept longest
            return arrays
        except Exception:   # corrupt: compute again and replace it
            pass
    arrays = compute()
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    _write(path, buf.getvalue())
    old = sorted(directory.glob(f"{name}-*.npz"), key=lambda p: p.stat().st_mtime)[:-KEEP_ARRAYS]
    for p in old:
        p.unlink(missing_ok=True)
    return arrays


def _write(path, blob):
    """Atomic write; a read-only cache only costs the next process its tracing."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(blob)
        os.replace(tmp, path)
    except OSError:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)


class stored_jit:
    """jax.jit(fn) whose traced program a later process loads instead of re-tracing.

    name and closure identify fn beyond the source: closure is the pytree of constants it closes
    over (hashed with ``fingerprint``). static_argnames: arguments (by name or position) fixed at
    trace time, as jax.jit's.
    """

    def __init__(self, fn, name, closure=(), static_argnames=()):
        self._fn, self._name, self._static = fn, name, tuple(static_argnames)
        self._signature = inspect.signature(fn)
        self._jit = jax.jit(fn, static_argnames=static_argnames)
        self._closure = closure
        self._calls = {}
        self._lock = threading.Lock()

    def prefetch(self, *args, **kwargs):
        """Load or trace, then compile and run once, in a background thread (XLA compiles
        without the GIL: the caller goes on with other work); a later call with arguments of the
        same shapes waits for it and then runs compiled. Errors are left to that call."""
        def work():
            try:
                jax.block_until_ready(self(*args, **kwargs))
            except Exception:
                pass
        t = threading.Thread(target=work, daemon=True)
        t.start()
        return t

    def __call__(self, *args, **kwargs):
        leaves, treedef = jax.tree_util.tree_flatten((args, kwargs))
        if any(isinstance(x, jax.core.Tracer) for x in leaves):
            return self._jit(*args, **kwargs)
        # every array committed to the device (in one transfer): a committed and an uncommitted
        # argument would otherwise compile (and cache) the same program twice
        put = [i for i, x in enumerate(leaves) if isinstance(x, np.ndarray)
               or (isinstance(x, jax.Array) and not x.committed)]
        if put:
            moved = jax.device_put([leaves[i] for i in put], jax.devices()[0])
            leaves = list(leaves)
            for i, x in zip(put, moved):
                leaves[i] = x
            args, kwargs = jax.tree_util.tree_unflatten(treedef, leaves)
        fixed = {}
        if self._static:    # static arguments, given by name or position, are fixed at trace time
            bound = self._signature.bind(*args, **kwargs).arguments
            fixed = {k: bound.pop(k) for k in self._static if k in bound}
            args, kwargs = (), dict(bound)
        sig = (jax.tree_util.tree_structure((args, kwargs)), repr(sorted(fixed.items())),
               tuple((np.shape(x), str(getattr(x, "dtype", type(x).__name__))) for x in leaves))
        with self._lock:    # one thread traces and compiles; the others wait for it
            if sig not in self._calls:
                fn = self._load(sig, args, kwargs, fixed)
                out = fn(*args, **kwargs)     # compiles
                self._calls[sig] = fn
                return out
        return self._calls[sig](*args, **kwargs)

    def _load(self, sig, args, kwargs, fixed):
        directory = _directory()
        if directory is None:
            return lambda *a, **k: self._jit(*a, **k, **fixed)
        treedef, *rest = sig     # the structure's text without object addresses
        ident = f"{_source_hash()} {self._name} {fingerprint(self._closure)} {_text(treedef)} {rest}"
        key = hashlib.sha256(ident.encode()).hexdigest()[:32]
        path = directory / f"{self._name}-{key}.bin"
        exp = None
        if path.is_file():
            try:
                exp = export.deserialize(bytearray(path.read_bytes()))
            except Exception:   # a corrupt or foreign file: trace again and replace it
                exp = None
        if exp is None:
            exp = export.export(jax.jit(lambda *a, **k: self._fn(*a, **k, **fixed)))(*args, **kwargs)
            _write(path, exp.serialize())
        return jax.jit(exp.call)
