"""Parameter sweeps: many designs of a controller through the whole chain (hybrid simulation,
muscle recruitment, knee joint reaction force), vmapped in memory-bounded chunks.

Each chunk's rows are written atomically to ``OUT/chunks``; a rerun skips finished chunks, so a
killed sweep resumes where it stopped. ``ray_address`` runs the chunks as Ray tasks instead.
"""
from __future__ import annotations

import json
import os
import socket
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from exojax.errors import InputError
from exojax.exo.design import stack_designs
from exojax.human.grf import GRF
from exojax.human.subject import cycle_part
from exojax.studies import constraints
from exojax.studies.divergence import first_divergence
from exojax.studies.objectives import design_objective
from exojax.studies.study import knee_jrf
from exojax.studies.sweep_spec import resolve, spec_digest

MEMORY_FRACTION = 0.4     # share of the available memory one chunk may use
PROBE_CHUNK = 64          # batch compiled first; its measured memory sets the chunk size
RECRUIT_CHUNK = 8         # frames per static-optimization step under the designs' vmap (8 x 64
                          # designs stay in cache; 2 cores: 11-12 designs/s, unchunked 5.6)


@dataclass
class Setup:
    """Everything that defines the subject and the simulation of a sweep (picklable for Ray)."""
    motion: str | None = None
    grf: str | None = None
    mass: float | None = None
    model: str | None = None
    cutoff: float = 12.0
    dt: float = 0.001
    lead_in: object = "auto"   # s, or 'auto' (the base design's settling time)
    force_velocity: bool = True
    base_design: dict = field(default_factory=dict)   # design overrides (JSON), as in --design
    objective: str | None = None   # exojax optimize's objective (peak|effort) as a column, or none
    recruitment: str = "static"    # muscle recruitment method (exojax.muscles.recruitment.METHODS)
    reserve_weight: float = 100.0  # the recruitment cost's w and knee-load weight (muscle_recruitment)
    knee_weight: float = 0.0
    reserve_limit: float | None = None   # limits of the dynamic recruitment (Nm, body weights)
    knee_limit: float | None = None

    def to_json(self):
        return dict(self.__dict__)


def design_batch(base, names, values):
    """Stacked designs (leading axis: design) with the named scalars set from ``values`` (n, P)."""
    values = np.asarray(values, dtype=float)
    stack = stack_designs(base, values.shape[0])
    for j, name in enumerate(names):
        path, idx = resolve(name, base)
        node = stack
        for k in path[:-1]:
            node = node[k]
        leaf = node[path[-1]]
        col = jnp.asarray(values[:, j])
        node[path[-1]] = col if idx is None else leaf.at[:, idx].set(col)
    return stack


class Engine:
    """A subject's Study and the compiled batched case function of each controller."""

    def __init__(self, setup):
        from exojax.exo.design import apply_overrides, default_design
        from exojax.studies.study import Study, prepare_subject
        self.setup = setup
        self.base = apply_overrides(default_design(), setup.base_design, "--design")
        sub = prepare_subject(_path(setup.motion), _path(setup.grf), setup.mass, _path(setup.model), setup.cutoff,
                              setup.dt, setup.lead_in, self.base)    # auto: the base design's lead-in
        self.study = Study(sub, setup.dt, setup.force_velocity, recruitment=setup.recruitment,
                           reserve_weight=setup.reserve_weight, knee_weight=setup.knee_weight,
                           reserve_limit=setup.reserve_limit, knee_limit=setup.knee_limit)
        self._fn = {}
        self.per_design_bytes = None

    @property
    def subject(self):
        return self.study.subject

    def batched(self, controller, n):
        """Compiled f(stacked designs) -> per-design case results, for a batch of n designs."""
        key = (controller, n)
        if key not in self._fn:
            study, kind = self.study, self.setup.objective
            # the optimizer's objective simulates and recruits again from the design (about 2x)
            objective = None if kind is None else design_objective(study, controller, kind)

            def one(design):
                r = case_result(study, controller, design)
                r["strap_excess"], r["actuator_excess"] = constraints.violations(r["exo"])
                if objective is not None:
                    value, aux = objective(design)
                    r["objective"] = {kind: value, f"{kind}.penalty": aux["penalty"]}
                return r
            names, vals = [], np.zeros((n, 0))
            c = jax.jit(jax.vmap(one)).lower(design_batch(self.base, names, vals)).compile()
            m = c.memory_analysis()
            if m is not None:
                self.per_design_bytes = (m.temp_size_in_bytes + m.output_size_in_bytes) / n
            self._fn[key] = c
        return self._fn[key]

    def chunk_size(self, controller, n_designs, budget_bytes=None):
        """Designs per chunk: as many as fit MEMORY_FRACTION of the available memory, measured on
        a compiled probe batch (at most PROBE_CHUNK designs)."""
        probe = min(PROBE_CHUNK, n_designs)
        self.batched(controller, probe)
        if self.per_design_bytes is None:
            return probe
        budget = available_memory() * MEMORY_FRACTION if budget_bytes is None else budget_bytes
        return int(max(1, min(probe, budget // self.per_design_bytes)))

    def rows(self, controller, names, values, chunk, summarize):
        """Metric rows (list of flat dicts) of the designs ``values`` (n <= chunk, padded)."""
        n = len(values)
        vals = np.concatenate([values, np.repeat(values[-1:], chunk - n, 0)]) if n < chunk else values
        designs = design_batch(self.base, names, vals)
        out = jax.device_get(self.batched(controller, chunk)(designs))
        designs = jax.device_get(designs)
        human_q = np.asarray(self.study.inputs.exo_q)[self.subject.cycle]   # what the exo joints follow
        rows = []
        for i in range(n):
            r = jax.tree_util.tree_map(lambda a, i=i: a[i], out)
            # the start-up transient (strap-mode decay, periodicity): host-side, as in Study.run
            r["transient"] = self.study.transient(jax.tree_util.tree_map(lambda a, i=i: a[i], designs), r["exo"])
            row = flatten(summarize(self.subject, r))
            row.update(limit_columns(r["strap_excess"], r["actuator_excess"]))
            # what `exojax run` refuses as diverged: metrics NaN or meaningless, never comfortable
            row["diverged"] = first_divergence({**r["exo"]._asdict(), "muscle activation":
                                                r["recruitment"].activation}, r["exo"].q - human_q) is not None
            if row["diverged"]:
                row.update({k: float("nan") for k in row if k.startswith("comfort_excess.")}, comfort_ok=False)
            row.update({f"objective.{k}": float(v) for k, v in r.get("objective", {}).items()})
            rows.append(row)
        return rows


def case_result(study, controller, design):
    """Study.run's traced part for one exo case (no host-side checks, so it vmaps): simulation,
    recruitment and knee joint reaction force over the reported cycle."""
    sub = study.subject
    exo = cycle_part(sub, study.simulator(controller)(design, study.inputs))
    grf = GRF(exo.grf_force, exo.grf_cop, exo.grf_free, exo.grf_moment, exo.residual)
    so = study.recruit(exo.tau, exo.grf_force, exo, chunk=RECRUIT_CHUNK)
    r = {"grf": grf, "tau": exo.tau, "recruitment": so, "exo": exo}
    r["knee_jrf"], r["knee_jrf_r"] = knee_jrf(sub, r, "l"), knee_jrf(sub, r, "r")
    return r


def limit_columns(strap, actuator):
    """Comfort-limit check (exojax.studies.constraints): the relative excess of each strap and
    actuator over its limit (0 = within)."""
    from exojax.exo.hybrid import STRAPS
    from exojax.exo.model import ACTUATORS
    cols = {f"comfort_excess.strap.{s}": float(v) for s, v in zip(STRAPS, np.asarray(strap))}
    cols.update({f"comfort_excess.actuator.{a}": float(v) for a, v in zip(ACTUATORS, np.asarray(actuator))})
    cols["comfort_ok"] = bool(np.all(np.asarray(strap) <= 0) and np.all(np.asarray(actuator) <= 0))
    return cols


def flatten(tree, prefix=""):
    """Nested dict -> {"a.b.c": value}; array scalars become Python numbers."""
    out = {}
    for k, v in tree.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v if isinstance(v, (bool, int, float, str)) else np.asarray(v).item()
    return out


def available_memory():
    try:
        with open("/proc/meminfo") as f:
            info = dict(line.split(":", 1) for line in f)
        return int(info["MemAvailable"].split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        return 4 << 30


def _path(p):
    return None if p is None else Path(p)


# --- the sweep: chunks on disk, resumable, local or on Ray ------------------------------------

_ENGINES = {}   # per process (the driver or a Ray worker): setup digest -> Engine


def engine_for(setup):
    key = spec_digest(setup.to_json())
    if key not in _ENGINES:
        _ENGINES[key] = Engine(setup)
    return _ENGINES[key]


def _task_rows(setup, controller, names, values, chunk, summarize):
    return engine_for(setup).rows(controller, names, values, chunk, summarize)


def _task_chunk_size(setup, controller, n):
    return engine_for(setup).chunk_size(controller, n)


def chunk_path(out, controller, k):
    return Path(out) / "chunks" / f"{controller}-{k:05d}.parquet"


def _finished(path):
    """A chunk table that is there and readable; an unreadable one (a damaged disk or copy; they are
    written atomically) is computed again, with a warning."""
    import pyarrow.parquet as pq
    if not path.exists():
        return False
    try:
        pq.read_metadata(path)
        return True
    except (OSError, ValueError) as e:
        warnings.warn(f"{path}: unreadable chunk table ({' '.join(str(e).split())[:120]}); computing it again")
        return False


def write_rows(path, rows):
    """Rows (list of flat dicts, same keys) -> Parquet, atomically (temp file + rename)."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    pq.write_table(pa.Table.from_pylist(rows), tmp)
    os.replace(tmp, path)


def read_table(path):
    """A sweep table (Parquet) -> dict of numpy columns."""
    import pyarrow.parquet as pq
    t = pq.read_table(path)
    return {c: t.column(c).to_numpy() for c in t.column_names}


def identity(spec, setup, controllers):
    """What makes two sweeps the same sweep (its digest names the sweep in its --out)."""
    return {"spec": spec.to_json(), "setup": setup.to_json(), "controllers": list(controllers)}


# the chunk tables' format: bumped whenever the columns of a row change (2: the diverged
# column; 3: strap magnitudes in the summary columns), so a resume never concatenates chunks
# of two formats
TABLE_FORMAT = 3


def check_manifest(out, identity, chunk):
    """The chunk size of the sweep already in ``out`` (or ``chunk``); InputError when ``out`` holds
    a different sweep, chunk tables of another format, or the sweep was started with another
    chunk size."""
    path = Path(out) / "sweep.json"
    if not path.exists():
        return chunk
    try:
        old = json.loads(path.read_text())
        old_digest, old_chunk = old["digest"], int(old["chunk"])
        old_format = int(old.get("table_format", 1))
    except (OSError, ValueError, KeyError, TypeError):
        raise InputError(path, "not a sweep manifest (use another --out)") from None
    if old_format != TABLE_FORMAT:
        raise InputError(out, f"holds chunk tables of format {old_format} (another exojax version; this one "
                              f"writes format {TABLE_FORMAT}); use another --out")
    if old_digest != spec_digest(identity):
        raise InputError(out, "holds a different sweep (other parameters, controllers or human options); "
                              "use another --out")
    if chunk is not None and chunk != old_chunk:
        raise InputError("--chunk", f"the sweep in {out} was started with --chunk {old_chunk}")
    return old_chunk


def run_sweep(out, spec, setup, controllers, summarize, chunk=None, ray_address=None, progress=None):
    """Run (or resume) a sweep into ``out``; returns a dict of counts and timings.

    summarize(subject, result) -> nested dict of one design's metrics (``exojax run``'s summary).
    """
    out = Path(out)
    ident = identity(spec, setup, controllers)
    chunk = check_manifest(out, ident, chunk)
    names, values = spec.names, spec.values()
    ray = _connect(ray_address) if ray_address else None
    t0 = time.perf_counter()
    local = engine_for(setup)            # validates the human inputs before anything is written
    if chunk is None:
        if ray is None:
            chunk = local.chunk_size(controllers[0], len(values))
        else:
            chunk = ray.get(ray.remote(_task_chunk_size).remote(setup, controllers[0], len(values)))
    out.mkdir(parents=True, exist_ok=True)
    if not (out / "sweep.json").exists():
        _write_json(out / "sweep.json", {"digest": spec_digest(ident), "chunk": chunk, "table_format": TABLE_FORMAT,
                                         **ident, "n_designs": len(values)})
    jobs = [(c, k) for c in controllers for k in range(-(-len(values) // chunk))]
    todo = [j for j in jobs if not _finished(chunk_path(out, *j))]
    stats = {"chunks": len(jobs), "computed": 0, "skipped": len(jobs) - len(todo), "chunk": chunk,
             "designs": len(values) * len(controllers), "designs_computed": 0, "diverged": 0}

    def finish(job, rows):
        c, k = job
        ids = range(k * chunk, k * chunk + len(rows))
        rows = [{"design_id": i, "controller": c, **dict(zip(names, map(float, values[i]))), **r}
                for i, r in zip(ids, rows)]
        write_rows(chunk_path(out, c, k), rows)
        stats["computed"] += 1
        stats["designs_computed"] += len(rows)
        stats["diverged"] += sum(r["diverged"] for r in rows)

    if ray is None and todo:
        local.batched(controllers[0], chunk)          # compile outside the timed part
    bar = _bar(len(jobs), stats["skipped"], progress)
    t1 = time.perf_counter()
    if ray is None:
        for job in todo:
            c, k = job
            finish(job, local.rows(c, names, values[k * chunk:(k + 1) * chunk], chunk, summarize))
            bar.update(1)
    else:
        task = ray.remote(_task_rows)
        pending = {task.remote(setup, c, names, values[k * chunk:(k + 1) * chunk], chunk, summarize): (c, k)
                   for c, k in todo}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            finish(pending.pop(done[0]), ray.get(done[0]))
            bar.update(1)
    bar.close()
    stats["compute_s"] = time.perf_counter() - t1
    stats["elapsed_s"] = time.perf_counter() - t0
    stats["per_design_bytes"] = local.per_design_bytes
    table = assemble(out, jobs)
    manifest = json.loads((out / "sweep.json").read_text())
    manifest["runs"] = manifest.get("runs", []) + [stats]
    _write_json(out / "sweep.json", manifest)
    return stats, table


def assemble(out, jobs):
    """Concatenate the chunk files into OUT/sweep.parquet and OUT/sweep.csv (atomically)."""
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq
    out = Path(out)
    table = pa.concat_tables([pq.read_table(chunk_path(out, *j)) for j in jobs])
    for name, write in (("sweep.parquet", pq.write_table), ("sweep.csv", pcsv.write_csv)):
        tmp = out / f".{name}.tmp-{os.getpid()}"
        write(table, tmp)
        os.replace(tmp, out / name)
    return {c: table.column(c).to_numpy() for c in table.column_names}


def _reachable(address, timeout=5.0):
    """OSError unless a HOST:PORT address (ray:// or not) takes a TCP connection: ray.init retries
    an unreachable one for minutes. 'auto' and other forms are left to Ray."""
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if host and port.isdigit():
        socket.create_connection((host, int(port)), timeout=timeout).close()


def _connect(address):
    try:
        import ray
    except ImportError:
        raise InputError("--ray-address", "Ray is not installed (pip install 'exojax[ray]')") from None
    if not ray.is_initialized():
        try:
            _reachable(address)
            ray.init(address=address, log_to_driver=False)
        except (OSError, ValueError, RuntimeError) as e:
            raise InputError("--ray-address", f"cannot connect to Ray at '{address}' ({e})") from None
    return ray


def _bar(total, initial, progress):
    from tqdm import tqdm
    return tqdm(total=total, initial=initial, unit="chunk", desc="exojax: sweep", disable=progress is False,
                leave=False)


def _write_json(path, obj):
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(obj, indent=2) + "\n")
    os.replace(tmp, path)
