"""Write outputs without leaving half-written results behind."""
from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from exojax.errors import InputError


def check_output_dir(path):
    """InputError unless ``path`` is (or can be created as) a writable directory: checked before
    any computation by creating and removing a probe directory where the outputs will go."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(path, "output directory names an existing file")
    base = path
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        raise InputError(path, f"cannot create the output directory: {base} is a file")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".exojax-probe-", dir=base))
    except OSError as e:
        raise InputError(path, f"output directory is not writable ({e.strerror})") from None


@contextmanager
def OutputDir(path):
    """Yield a temp dir next to ``path``; on clean exit move its files into ``path``.

    Files replace same-named files already in ``path`` (which is created if needed);
    other files there are kept. On an exception the temp dir is deleted and ``path``
    is left untouched. Subdirectories are moved as whole trees.
    """
    path = Path(path)
    check_output_dir(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.tmp-", dir=path.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    try:
        path.mkdir(parents=True, exist_ok=True)
        for item in sorted(tmp.iterdir()):
            dest = path / item.name
            if item.is_dir():
                if dest.exists():
                    shutil.rmtree(dest) if dest.is_dir() else dest.unlink()
                shutil.move(str(item), str(dest))
            else:
                if dest.is_dir():
                    shutil.rmtree(dest)
                os.replace(item, dest)  # same filesystem: atomic per file
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _plain(obj):
    """numpy scalars/arrays -> Python types; NaN/inf -> ValueError."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ValueError(f"non-finite value {obj} cannot be written to JSON")
    return obj


def write_json(path, obj):
    """Write ``obj`` as JSON (indent=2). numpy values are converted; NaN/inf raise ValueError."""
    text = json.dumps(_plain(obj), indent=2, allow_nan=False)
    Path(path).write_text(text + "\n")
