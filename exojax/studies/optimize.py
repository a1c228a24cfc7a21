"""Gradient-based exoskeleton design optimization.

optax Adam (after global-norm gradient clipping) on the design space's unconstrained variables
z (exojax.studies.design_space), one jitted value-and-grad of the whole chain: hybrid
simulation, controller least squares, muscle recruitment, objective and device-limit
penalties. On a plateau (the best loss improved by less than ``tol`` relative over ``patience``
steps) the learning rate drops by ``lr_factor``, at most ``lr_drops`` times; the next plateau,
or ``steps`` steps, stops it. An orbax checkpoint after every step holds z, the
optimizer state, the step, the best design so far and the history, so a killed run resumed
from it continues exactly (same parameters, same history).
"""
from __future__ import annotations

import json
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from exojax.errors import InputError
from exojax.exo.controllers import CONTROLLERS
from exojax.studies.constraints import Limits, as_numbers
from exojax.studies.design_space import DesignSpace
from exojax.studies.objectives import OBJECTIVES, REPORTED, RESERVE_WEIGHT, TEMPERATURE, muscle_columns

CKPT = "ckpt"


@dataclass
class Settings:
    """Everything that defines an optimization run (a resumed run must match it, except steps)."""
    controller: str = "mac"
    families: tuple = ()
    objective: str = "peak"
    recruitment: str = "static"   # muscle recruitment method (exojax.muscles.recruitment.METHODS)
    reserve_weight: float = 100.0  # the recruitment cost's w and knee-load weight (muscle_recruitment)
    knee_weight: float = 0.0
    reserve_limit: float | None = None   # limits of the dynamic recruitment (Nm, body weights)
    knee_limit: float | None = None
    muscles: tuple = REPORTED
    temperature: float = TEMPERATURE   # smooth-max temperature of the peak objective (activation)
    objective_reserve: float = RESERVE_WEIGHT   # per Nm^2 of mean squared reserve torque (peak objective)
    steps: int = 300
    lr: float = 0.1
    clip: float = 1.0          # global gradient-norm clip (in z)
    patience: int = 20
    tol: float = 1e-4
    lr_drops: int = 2          # learning-rate drops on a plateau before it stops the run
    lr_factor: float = 0.2
    limits: Limits = field(default_factory=Limits)
    motion: dict = field(default_factory=dict)   # what defines the subject and the motion

    def key(self):
        """The settings a checkpoint must share to be resumed."""
        d = asdict(self)
        d.pop("steps")
        d["limits"] = dict(self.limits._asdict())
        return json.loads(json.dumps(d, default=str))


def check_settings(s, human_muscles=None):
    """Raise InputError on impossible settings (before anything is computed or written)."""
    if s.controller not in CONTROLLERS:
        raise InputError("--controller", f"unknown controller '{s.controller}' (choose from {', '.join(CONTROLLERS)})")
    if s.objective not in OBJECTIVES:
        raise InputError("--objective", f"unknown objective '{s.objective}' (choose from {', '.join(OBJECTIVES)})")
    from exojax.muscles.recruitment import check_options
    check_options(s.recruitment, s.reserve_weight, s.knee_weight, s.reserve_limit, s.knee_limit)
    if not (isinstance(s.steps, int) and s.steps > 0):
        raise InputError("--steps", f"number of steps must be a positive integer, got {s.steps}")
    if not (np.isfinite(s.lr) and s.lr > 0):
        raise InputError("--lr", f"learning rate must be positive, got {s.lr}")
    if not (np.isfinite(s.clip) and s.clip > 0):
        raise InputError("--clip", f"gradient clip norm must be positive, got {s.clip}")
    if not s.patience > 0:
        raise InputError("--patience", f"patience must be a positive number of steps, got {s.patience}")
    if not (isinstance(s.lr_drops, int) and s.lr_drops >= 0):
        raise InputError("--lr-drops", f"number of learning-rate drops must be an integer >= 0, got {s.lr_drops}")
    if not (np.isfinite(s.lr_factor) and 0 < s.lr_factor < 1):
        raise InputError("--lr-factor", f"learning-rate factor must be in (0, 1), got {s.lr_factor}")
    for name in ("femur", "tibia", "actuator", "muscle_rise", "displacement"):
        v = getattr(s.limits, name)
        if v is not None and not (np.isfinite(v) and v > 0):
            raise InputError(f"--{name.replace('_', '-')}-limit", f"limit must be positive, got {v}")
    if not (np.isfinite(s.temperature) and s.temperature > 0):
        raise InputError("--temperature", f"smooth-max temperature must be positive, got {s.temperature}")
    if not (np.isfinite(s.objective_reserve) and s.objective_reserve >= 0):
        raise InputError("--objective-reserve", f"reserve weight must be >= 0, got {s.objective_reserve}")
    if not (np.isfinite(s.limits.weight) and s.limits.weight > 0):
        raise InputError("--penalty-weight", f"penalty weight must be positive, got {s.limits.weight}")
    if human_muscles is not None:
        muscle_columns(human_muscles, s.muscles)


class Checkpoints:
    """orbax checkpoints of the optimizer in DIR/ckpt, plus the settings they belong to."""

    def __init__(self, out):
        self.dir = Path(out).resolve() / CKPT

    def _manager(self):
        import orbax.checkpoint as ocp
        opts = ocp.CheckpointManagerOptions(max_to_keep=2, enable_async_checkpointing=False,
                                            cleanup_tmp_directories=True)
        return ocp.CheckpointManager(self.dir, options=opts)

    def restore(self, settings, space, opt_init):
        """The saved run state; InputError if missing, corrupt or from other settings."""
        import jax
        import orbax.checkpoint as ocp
        where = str(self.dir)
        try:
            saved = json.loads((self.dir / "settings.json").read_text())
        except OSError:
            raise InputError(where, "no checkpoint to resume (run without --resume first)") from None
        except ValueError as e:
            raise InputError(where, f"corrupt checkpoint settings ({e})") from None
        mine = {**settings.key(), "parameters": space.labels()}
        diff = [k for k in mine if saved.get(k) != mine[k]]
        if diff:
            raise InputError(where, f"checkpoint was written with other settings ({', '.join(diff)})")
        try:
            mgr = self._manager()
            step = mgr.latest_step()
            if step is None:
                raise InputError(where, "no checkpoint to resume (run without --resume first)")
            state = mgr.restore(step, args=ocp.args.StandardRestore())
        except InputError:
            raise
        except Exception as e:  # noqa: BLE001 -- orbax raises many kinds on a damaged directory
            raise InputError(where, f"corrupt checkpoint ({type(e).__name__}: {str(e).splitlines()[0][:120]})") from None
        z = np.asarray(state["z"], float)
        if z.shape != (space.size,) or int(state["step"]) != step:
            raise InputError(where, "checkpoint does not match the design space")
        treedef = jax.tree_util.tree_structure(opt_init(z))
        leaves = [np.asarray(state["opt"][str(i)]) for i in range(treedef.num_leaves)]
        state["opt"] = jax.tree_util.tree_unflatten(treedef, leaves)
        return state

    def start(self, settings, space):
        """A fresh run: old checkpoints in DIR/ckpt are replaced."""
        if self.dir.exists():
            shutil.rmtree(self.dir)
        self.dir.mkdir(parents=True)
        key = {**settings.key(), "parameters": space.labels()}
        (self.dir / "settings.json").write_text(json.dumps(key, indent=1))

    def save(self, step, state):
        import jax
        import orbax.checkpoint as ocp
        leaves = jax.tree_util.tree_leaves(state["opt"])
        item = {**state, "opt": {str(i): np.asarray(v) for i, v in enumerate(leaves)}}
        mgr = self._manager()
        mgr.save(step, args=ocp.args.StandardSave(item))
        mgr.wait_until_finished()
        mgr.close()


def make_optimizer(s):
    import optax
    return optax.chain(optax.clip_by_global_norm(s.clip), optax.inject_hyperparams(optax.adam)(learning_rate=s.lr))


def with_lr(opt_state, lr):
    """make_optimizer's state with another learning rate (Adam's moments kept)."""
    import jax.numpy as jnp
    clip, adam = opt_state
    return (clip, adam._replace(hyperparams={**adam.hyperparams, "learning_rate": jnp.asarray(lr)}))


@dataclass
class Result:
    space: DesignSpace
    design: dict             # best design (lowest loss among the evaluated steps)
    start: dict              # start design
    best_step: int
    columns: list
    history: np.ndarray      # (steps, columns)
    stopped: str             # "steps" | "plateau" (after the last lr drop) | "not finite"
    settings: Settings


HISTORY_HEAD = ["step", "loss", "objective", "penalty", "reserve_Nm2", "effort", "grad_norm", "lr"]   # _row's order
LR = HISTORY_HEAD.index("lr")


def history_columns(space, muscles):
    from exojax.exo.hybrid import STRAPS
    from exojax.exo.model import ACTUATORS
    return (list(HISTORY_HEAD)
            + [f"peak_{m}" for m in muscles] + [f"smooth_peak_{m}" for m in muscles]
            + [f"strap_{n}_N" for n in STRAPS] + [f"actuator_{a}_N" for a in ACTUATORS]
            + [f"strap_{n}_displacement_m" for n in STRAPS] + list(space.labels()))


def _plateau(losses, patience, tol):
    if len(losses) <= patience:
        return False
    best_before = min(losses[:-patience])
    return min(losses[-patience:]) > best_before - tol * abs(best_before)


def _since_drop(rows):
    """The rows evaluated at the current learning rate."""
    k = len(rows)
    while k > 0 and rows[k - 1][LR] == rows[-1][LR]:
        k -= 1
    return rows[k:]


def optimize(study, settings, space, start_design, out, resume=False, frames=None, show_progress=True):
    """Run (or resume) the optimization; checkpoints and history.csv go to ``out``."""
    import jax
    import jax.numpy as jnp
    import optax

    from exojax.studies.objectives import design_objective
    check_settings(settings, study.subject.human)
    opt = make_optimizer(settings)
    ckpt = Checkpoints(out)
    z0 = space.from_design(start_design)
    if resume:
        st = ckpt.restore(settings, space, opt.init)
        z, opt_state, k0 = np.asarray(st["z"]), st["opt"], int(st["step"])
        hist, ref = [list(r) for r in np.asarray(st["history"]).reshape(k0, -1)], np.asarray(st["reference"])
        best = (int(st["best_step"]), np.asarray(st["best_z"]))
        stopped = str(np.asarray(st["stopped"]).tobytes(), "ascii").strip()
    else:
        z, opt_state, k0, hist, ref, best, stopped = z0, opt.init(jnp.asarray(z0)), 0, [], None, None, ""
    f = design_objective(study, settings.controller, settings.objective, settings.muscles,
                         settings.limits, frames=frames, temperature=settings.temperature,
                         reserve_weight=settings.objective_reserve, method=settings.recruitment)
    base = jax.tree_util.tree_map(jnp.asarray, start_design)
    # limits are jit arguments: other limits reuse the compiled gradient (and the compile cache)
    loss = lambda zz, r, lim: f(space.to_design(zz, base), r, lim)
    vg = jax.jit(jax.value_and_grad(loss, has_aux=True))
    columns = history_columns(space, settings.muscles)
    if not resume:
        ckpt.start(settings, space)
    bar = _bar(settings.steps, k0, show_progress)
    no_ref = np.full(len(settings.muscles), np.inf)
    limits = as_numbers(settings.limits)
    for k in range(k0, settings.steps if not stopped else k0):
        (value, aux), g = vg(jnp.asarray(z), jnp.asarray(no_ref if ref is None else ref), limits)
        value, gn = float(value), float(jnp.linalg.norm(g))
        aux = jax.tree_util.tree_map(np.asarray, aux)
        if ref is None:
            ref = aux["smooth_peak"]        # the start design: its rise penalty is zero either way
        lr = float(opt_state[1].hyperparams["learning_rate"])
        hist.append(_row(k, value, gn, lr, aux, np.asarray(space.values(z))))
        if best is None or value < hist[best[0]][1]:
            best = (k, np.asarray(z))
        if not (np.isfinite(value) and np.isfinite(gn)):
            stopped = "not finite"
        else:
            updates, opt_state = opt.update(g, opt_state, jnp.asarray(z))
            z = np.asarray(optax.apply_updates(jnp.asarray(z), updates))
            if _plateau([r[1] for r in _since_drop(hist)], settings.patience, settings.tol):
                drops = round(np.log(lr / settings.lr) / np.log(settings.lr_factor))
                if drops < settings.lr_drops:
                    opt_state = with_lr(opt_state, lr * settings.lr_factor)
                else:
                    stopped = "plateau"
        ckpt.save(k + 1, {"z": z, "opt": opt_state, "step": np.int64(k + 1), "history": np.asarray(hist),
                          "reference": np.asarray(ref), "best_step": np.int64(best[0]), "best_z": best[1],
                          "stopped": np.frombuffer(f"{stopped:<10}".encode(), np.uint8)})
        write_history(Path(out) / "history.csv", columns, hist)
        bar.update(1)
        bar.set_postfix(loss=f"{value:.4f}", peak=f"{np.mean(aux['true_peak']):.3f}", g=f"{gn:.2e}")
        if stopped:
            break
    bar.close()
    best_design = jax.tree_util.tree_map(np.asarray, space.to_design(best[1], base))
    return Result(space, best_design, start_design, best[0], columns, np.asarray(hist),
                  stopped or "steps", settings)


def _row(k, value, gn, lr, aux, params):
    return ([k, value, float(aux["objective"]), float(aux["penalty"]), float(aux["reserve"]),
             float(aux["effort"]), gn, lr] + list(aux["true_peak"]) + list(aux["smooth_peak"])
            + list(aux["peak_strap"]) + list(aux["peak_actuator"]) + list(aux["peak_displacement"]) + list(params))


def write_history(path, columns, rows):
    """history.csv: one row per evaluated step (full float64 precision, reproducible)."""
    text = ",".join(columns) + "\n" + "".join(",".join(repr(float(v)) for v in r) + "\n" for r in rows)
    tmp = Path(path).with_suffix(".csv.tmp")
    tmp.write_text(text)
    tmp.replace(path)


def _bar(total, initial, show):
    from tqdm import tqdm
    return tqdm(total=total, initial=initial, disable=not show, desc="exojax: optimize", unit="step",
                dynamic_ncols=True)
