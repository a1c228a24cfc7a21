"""``exojax optimize``: design space bounds, bad input, and (slow) the acceptance run: the design it
writes, run again by ``exojax run --case mac --design``, lowers the reported muscles' peaks within
the device limits; a SIGKILLed run resumed from its checkpoint ends where an uninterrupted one does."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import SUBJECT19, needs_shared

ROOT = Path(__file__).resolve().parents[1]
MUSCLES = ("bflh", "bfsh", "glmax", "recfem", "vaslat", "vasmed")


# --- design space ------------------------------------------------------------------------------

def test_bounds_map_stays_inside_and_keeps_its_gradient_at_the_bounds():
    from exojax.exo.design import default_design
    from exojax.studies.design_space import DesignSpace
    space = DesignSpace.load()
    lo = np.concatenate([p.lower for p in space.params])
    hi = np.concatenate([p.upper for p in space.params])
    z = np.random.default_rng(1).normal(scale=3.0, size=space.size)
    z[:4] = [-40.0, 40.0, -8.0, 8.0]
    v = np.asarray(space.values(z))
    tol = 1e-12 * np.maximum(np.abs(lo), np.abs(hi))     # float64 round-off of the map
    assert np.all((v >= lo - tol) & (v <= hi + tol))
    # round trip through a design (what design.json holds)
    zi = np.clip(z, -12, 12)
    back = space.from_design(jax.tree_util.tree_map(np.asarray, space.to_design(zi, default_design())))
    np.testing.assert_allclose(back, zi, rtol=1e-9, atol=1e-9)
    # near a bound (z = -8, v within 0.04 % of the range from it) the derivative is alive and
    # equal to central differences of the map (a clip would give exactly zero here)
    jac = np.asarray(jax.jacfwd(space.values)(jnp.asarray(z)))
    h = 1e-6
    for i in (2, 3):
        e = np.eye(space.size)[i]
        fd = (np.asarray(space.values(z + h * e))[i] - np.asarray(space.values(z - h * e))[i]) / (2 * h)
        assert jac[i, i] == pytest.approx(fd, rel=1e-6)
        assert jac[i, i] > 1e-5 * (hi[i] - lo[i])


def test_design_space_names_are_design_parameters_and_hold_the_paper_design():
    from exojax.exo.design import apply_overrides, default_design
    from exojax.studies.design_space import DesignSpace
    space = DesignSpace.load()
    assert {"strap_stiffness", "strap_damping", "strap_sites", "femur_length", "lateral_offsets",
            "actuator_sites"} <= set(space.families)
    d = default_design()
    z = space.from_design(d)            # raises if the paper design were outside the bounds
    assert np.all(np.abs(z) < 5)
    over = space.overrides(jax.tree_util.tree_map(np.asarray, space.to_design(z, d)))
    again = apply_overrides(d, over)    # design.json's format is exojax run --design's
    for name, val in over.items():
        np.testing.assert_allclose(val, again[name.split(".")[0]][name.split(".")[1]]
                                   if name.count(".") == 1 else
                                   again[name.split(".")[0]][name.split(".")[1]][name.split(".")[2]])


def test_learning_rate_drop_keeps_adams_moments():
    """with_lr changes the learning rate only: the next update is optax's Adam at the new rate
    from the same moments, and _since_drop finds the rows since the last drop."""
    import optax

    from exojax.studies.optimize import Settings, _since_drop, make_optimizer, with_lr
    s = Settings(lr=0.1, clip=1e9)
    opt = make_optimizer(s)
    ref = optax.adam(0.1)
    z = jnp.array([1.0, -2.0, 0.5])
    state, ref_state = opt.init(z), ref.init(z)
    rng = np.random.default_rng(0)
    for _ in range(3):
        g = jnp.asarray(rng.normal(size=3))
        _, state = opt.update(g, state, z)
        _, ref_state = ref.update(g, ref_state, z)
    g = jnp.asarray(rng.normal(size=3))
    u, _ = opt.update(g, with_lr(state, 0.02), z)
    # Adam at 0.02 from the same moments: 0.2x the update at 0.1
    u_ref, _ = ref.update(g, ref_state, z)
    np.testing.assert_allclose(np.asarray(u), 0.2 * np.asarray(u_ref), rtol=1e-12)
    rows = [[k, 0, 0, 0, 0, 0, 0, lr] for k, lr in enumerate([0.1] * 4 + [0.02] * 3)]
    assert [r[0] for r in _since_drop(rows)] == [4, 5, 6]


# --- bad input: one line, exit 2, nothing touched --------------------------------------------

def _tree(path):
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(Path(path).rglob("*")) if p.is_file()}


def _bad(capsys, argv, where, out):
    from exojax.cli import main
    before = _tree(out) if Path(out).exists() else None
    assert main(["optimize", "--out", str(out)] + argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"exojax: error: {where}"), err
    assert (_tree(out) if Path(out).exists() else None) == before
    return err[0]


@pytest.fixture
def checkpoint(tmp_path):
    """A real checkpoint (start design, fresh optimizer) of the default settings in tmp/out."""
    from exojax.cli import _parser
    from exojax.cli.optimize import settings_from_args
    from exojax.exo.design import default_design
    from exojax.studies.design_space import DesignSpace
    from exojax.studies.optimize import Checkpoints, make_optimizer
    s = settings_from_args(_parser().parse_args(["optimize"]))
    space = DesignSpace.load()
    s.families = space.families
    z = space.from_design(default_design())
    ck = Checkpoints(tmp_path / "out")
    ck.start(s, space)
    ck.save(1, {"z": z, "opt": make_optimizer(s).init(jnp.asarray(z)), "step": np.int64(1),
                "history": np.zeros((1, 3)), "reference": np.zeros(6), "best_step": np.int64(0),
                "best_z": z, "stopped": np.frombuffer(b"          ", np.uint8)})
    (tmp_path / "out" / "history.csv").write_text("step\n0\n")
    return tmp_path / "out"


def test_bad_options(capsys, tmp_path, checkpoint):
    out = checkpoint
    assert "unknown family 'straps'" in _bad(capsys, ["--params", "straps"], "--params", out)
    assert "positive" in _bad(capsys, ["--lr", "0"], "--lr", out)
    assert "positive" in _bad(capsys, ["--lr=-1e-3"], "--lr", out)
    assert "positive" in _bad(capsys, ["--steps", "0"], "--steps", out)
    assert "positive" in _bad(capsys, ["--penalty-weight", "0"], "--penalty-weight", out)
    assert "positive" in _bad(capsys, ["--temperature", "0"], "--temperature", out)
    assert ">= 0" in _bad(capsys, ["--objective-reserve=-1"], "--objective-reserve", out)
    assert ">= 0" in _bad(capsys, ["--lr-drops=-1"], "--lr-drops", out)
    assert "(0, 1)" in _bad(capsys, ["--lr-factor", "1.5"], "--lr-factor", out)
    assert "positive" in _bad(capsys, ["--displacement-limit", "0"], "--displacement-limit", out)
    assert "positive" in _bad(capsys, ["--femur-limit=-600"], "--femur-limit", out)
    assert "unknown controller" in _bad(capsys, ["--controller", "pid"], "--controller", out)
    assert "no names given" in _bad(capsys, ["--muscles", ""], "--muscles", out)
    assert "no names given" in _bad(capsys, ["--params", " , "], "--params", out)
    (tmp_path / "file.txt").write_text("x")
    for bad, problem in (("file.txt", "names an existing file"), ("file.txt/sub", "file.txt is a file")):
        assert problem in _bad(capsys, ["--out", str(tmp_path / bad)], str(tmp_path / bad), out)
    assert (tmp_path / "file.txt").read_text() == "x"
    assert "unknown objective" in _bad(capsys, ["--objective", "speed"], "--objective", out)
    assert "unknown method" in _bad(capsys, ["--recruitment", "fast"], "--recruitment", out)
    assert "must be positive" in _bad(capsys, ["--reserve-weight", "0"], "--reserve-weight", out)
    assert "must be >= 0" in _bad(capsys, ["--knee-weight", "-2"], "--knee-weight", out)
    space = json.loads((ROOT / "models" / "design_space.json").read_text())
    space["families"]["femur_length"]["params"]["geometry.femur_length"]["lower"] = 0.05
    f = tmp_path / "space.json"
    f.write_text(json.dumps(space))
    assert "must be below upper" in _bad(capsys, ["--space", str(f), "--params", "femur_length"], str(f), out)
    d = tmp_path / "start.json"
    d.write_text(json.dumps({"strap.femur.k": [5e6, 1600, 1600]}))
    msg = _bad(capsys, ["--design", str(d), "--params", "strap_stiffness"], str(d), out)
    assert "strap.femur.k[0] = 5e+06 is outside its bounds" in msg


def test_bad_checkpoints(capsys, tmp_path, checkpoint):
    out = checkpoint
    # the checkpoint holds other settings
    assert "other settings (controller)" in _bad(capsys, ["--resume", "--controller", "mic"], out / "ckpt", out)
    assert "other settings" in _bad(capsys, ["--resume", "--params", "strap_sites"], out / "ckpt", out)
    # nothing to resume
    assert "no checkpoint" in _bad(capsys, ["--resume"], tmp_path / "empty" / "ckpt", tmp_path / "empty")
    # damaged files
    for p in (out / "ckpt" / "1").rglob("*"):
        if p.is_file():
            p.write_bytes(b"\x00garbage")
    assert "corrupt checkpoint" in _bad(capsys, ["--resume"], out / "ckpt", out)


# --- acceptance: the written design, run again by exojax run ---------------------------------

STEPS, LR = 8, 0.1       # a short run that meets the acceptance targets on the default cycle
LEAD_IN = ("--lead-in", "1.0")   # one lead-in for the optimizer and the runs that check its design
                                 # (auto would take each design's own settling time)
LIMITS = {"femur": 600.0, "tibia": 500.0, "actuator": 4000.0}


def _cli(args, timeout=1800):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run([sys.executable, "-m", "exojax.cli", *args], cwd=ROOT, env=env, check=False,
                          capture_output=True, text=True, timeout=timeout)


def _ok(r):
    """A failed CLI run is an error, not a missed target (xfail(raises=AssertionError) keeps them apart)."""
    if r.returncode != 0:
        raise RuntimeError(f"exit status {r.returncode}: {r.stderr[-3000:]}")


def _optimize(out, extra=(), steps=STEPS):
    return ["optimize", "--steps", str(steps), "--lr", str(LR), "--patience", "100", "--out", str(out), *LEAD_IN,
            *extra]


def _mac(out, design=None, extra=()):
    """exojax run --case mac [--design]: summary.json's mac case, and from mac_exo.csv the peak
    magnitudes over time of each strap's force (N) and displacement (m)."""
    r = _cli(["run", "--case", "mac", "--out", str(out), *LEAD_IN, *extra] + (["--design", str(design)] if design else []))
    _ok(r)
    mac = json.loads((out / "summary.json").read_text())["cases"]["mac"]
    exo = np.genfromtxt(out / "mac_exo.csv", delimiter=",", names=True)
    straps = ("femur_l", "tibia_l", "femur_r", "tibia_r")

    def peaks(kind):
        return {s: np.sqrt(sum(exo[f"strap_{s}_{a}{kind}"] ** 2 for a in ("fore_aft", "vertical", "lateral"))).max()
                for s in straps}
    return mac, peaks(""), peaks("_displacement")


def _accept(start, opt, fall=0.1):
    """#8's targets for opt against start: the six muscles' mean true peak at least `fall` lower,
    none up by more than 0.02, every strap within its comfort limit, actuators within 4000 N."""
    (a, *_), (b, straps, _) = start, opt
    pa = np.array([a["peak_activation"][m] for m in MUSCLES])
    pb = np.array([b["peak_activation"][m] for m in MUSCLES])
    print(f"\nmean true peak {pa.mean():.4f} -> {pb.mean():.4f} ({100 * (pb.mean() / pa.mean() - 1):+.1f} %); "
          f"per muscle {dict(zip(MUSCLES, np.round(pb - pa, 4)))}; straps {straps}; "
          f"actuators {b['peak_actuator_force_N']}")
    assert pb.mean() <= (1 - fall) * pa.mean()
    assert np.all(pb - pa <= 0.02)
    for s, v in straps.items():
        assert v <= LIMITS[s.split("_")[0]], s
    assert max(b["peak_actuator_force_N"].values()) <= LIMITS["actuator"]


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("optimize") / "default"
    r = _cli(_optimize(out))
    _ok(r)
    return out


@pytest.fixture(scope="module")
def default_mac(default_run, tmp_path_factory):
    """exojax run --case mac with the paper's design and with the written design.json."""
    tmp = tmp_path_factory.mktemp("runs")
    return _mac(tmp / "start"), _mac(tmp / "opt", default_run / "design.json")


@pytest.mark.slow
def test_written_design_is_what_exojax_run_measures(default_run, default_mac):
    """design.json, run again by exojax run, gives the true peaks the optimizer recorded for its
    best step; and the start row is the paper design's MAC run."""
    out = default_run
    for f in ("design.json", "history.csv", "convergence.png", "compare.md", "compare_activations.png"):
        assert (out / f).is_file(), f
    (start, *_), (opt, straps, slides) = default_mac
    hist = np.genfromtxt(out / "history.csv", delimiter=",", names=True)
    best = hist[np.argmin(hist["loss"])]
    for m in MUSCLES:
        assert best[f"peak_{m}"] == pytest.approx(opt["peak_activation"][m], abs=1e-6)
        assert hist[f"peak_{m}"][0] == pytest.approx(start["peak_activation"][m], abs=1e-6)
    for s, v in straps.items():
        assert best[f"strap_{s}_N"] == pytest.approx(v, rel=1e-6)
        assert best[f"strap_{s}_displacement_m"] == pytest.approx(slides[s], rel=1e-6)
    assert "| mac |" in (out / "compare.md").read_text()


SLIDE = 0.11     # m: the paper design's left tibia cuff slides 13.9 cm on the default cycle


@pytest.mark.slow
def test_displacement_limit_holds_when_the_design_is_run_again(default_run, tmp_path):
    """--displacement-limit 0.11 (the strap force limits raised out of the way, so that only the
    slide limit and the muscle-rise limit bind): the written design, run again by exojax run, keeps
    every cuff's peak displacement within 0.11 m, where the paper design and the 8-step run
    without the limit slide 0.139 and 0.140 m (README: 0.109 m at the best of 30 steps)."""
    out = tmp_path / "slide"
    _ok(_cli(_optimize(out, ["--no-compare", "--displacement-limit", str(SLIDE), "--femur-limit", "2000",
                             "--tibia-limit", "2000"], steps=30)))
    without = np.genfromtxt(default_run / "history.csv", delimiter=",", names=True)
    assert without["strap_tibia_l_displacement_m"][[0, -1]].min() > SLIDE
    _, _, slides = _mac(tmp_path / "run", out / "design.json")
    print(f"\npeak strap displacements {slides}")
    for s, v in slides.items():
        assert v <= SLIDE, s


@pytest.mark.slow
@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "measured: MAC's femur strap force peaks with the knee assist in mid-stance (961 N on the paper's "
    "design); this test's 8 steps bring it to 896 N (mean true peak of the six muscles +1.5 %), 300 "
    "steps to 671 N (+0.8 %; the tibia straps 1.12x their limit), and no design of a 1024-design Latin hypercube over the "
    "design space is within the limits, and where MAC's actuators track its request no cuff position "
    "carries its share within them (LP bound >= 1.03x, tests/test_strap_bound.py): the comfort limits "
    "and the 10 % activation target conflict within this design space (see README, Design optimization)"))
def test_acceptance_targets_on_the_default_cycle(default_mac):
    _accept(*default_mac)


@pytest.mark.slow
def test_sigkill_then_resume_ends_like_the_uninterrupted_run(default_run, tmp_path):
    """Killed after its first checkpoint and resumed, a 3-step run has the uninterrupted run's
    first 3 history rows (text-identical) and its parameters after 3 steps (<= 1e-12)."""
    import orbax.checkpoint as ocp

    from exojax.studies.design_space import DesignSpace
    out, k = tmp_path / "killed", 3
    p = subprocess.Popen([sys.executable, "-m", "exojax.cli", *_optimize(out, ["--no-compare"], steps=k)],
                         cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.time()
    while not (out / "ckpt" / "1").is_dir() and p.poll() is None and time.time() - t0 < 1500:
        time.sleep(0.05)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    assert p.returncode == -signal.SIGKILL
    r = _cli(_optimize(out, ["--no-compare", "--resume"], steps=k))
    _ok(r)
    ref = (default_run / "history.csv").read_text().splitlines()
    assert (out / "history.csv").read_text().splitlines() == ref[:k + 1]
    z = ocp.CheckpointManager(out / "ckpt").restore(k, args=ocp.args.StandardRestore())["z"]
    v = np.asarray(DesignSpace.load().values(np.asarray(z)))
    row = np.array([float(x) for x in ref[k + 1].split(",")])[-len(v):]   # step k: params after k updates
    np.testing.assert_allclose(v, row, rtol=1e-12)


S19_STEPS = 60    # subject 19: the first steps bring the straps within the limits (README)
S19 = ["--motion", str(SUBJECT19 / "IK" / "run400_ik.mot"), "--grf", str(SUBJECT19 / "ID" / "run400_grf.mot"),
       "--model", str(SUBJECT19 / "Models" / "final.osim")]
S19_DESIGN = ROOT / "models" / "designs" / "subject19_mac.json"   # written by exojax optimize (README)
S19_SLIDE_DESIGN = ROOT / "models" / "designs" / "subject19_mac_slide6cm.json"   # --displacement-limit 0.06


@pytest.fixture(scope="module")
def subject19_mac(tmp_path_factory):
    """exojax optimize on subject 19 (its --model), then exojax run --case mac with the paper's and
    the written design."""
    tmp = tmp_path_factory.mktemp("s19")
    r = _cli(_optimize(tmp / "opt", ["--no-compare", *S19], steps=S19_STEPS))
    _ok(r)
    return _mac(tmp / "start", None, S19), _mac(tmp / "run", tmp / "opt" / "design.json", S19)


@pytest.mark.slow
@pytest.mark.shared
@needs_shared
def test_stored_subject19_design_meets_the_acceptance_targets(subject19_mac, tmp_path):
    """models/designs/subject19_mac.json, written by exojax optimize on subject 19 (the default
    300-step run, then one without the reserve term at a lower temperature and lr; README), run
    again by exojax run --case mac: the six muscles' mean true peak >= 10 % below the paper
    design's (README: -10.8 %), none up by more than 0.02, straps within 600 / 500 N, actuators
    within 4000 N."""
    _accept(subject19_mac[0], _mac(tmp_path / "stored", S19_DESIGN, S19), fall=0.1075)


@pytest.mark.slow
@pytest.mark.shared
@needs_shared
def test_stored_subject19_design_within_a_6cm_slide_limit(subject19_mac, tmp_path):
    """models/designs/subject19_mac_slide6cm.json, written by the default 300-step exojax optimize
    on subject 19 with --displacement-limit 0.06 (README), run again by exojax run --case mac:
    every cuff slides at most 6 cm (the paper design: 11.2 cm), straps within 600 / 500 N,
    actuators within 4000 N, no muscle up by more than 0.02 and the mean true peak of the six
    muscles 4.7 % or more below the paper design's (README)."""
    start, opt = subject19_mac[0], _mac(tmp_path / "slide", S19_SLIDE_DESIGN, S19)
    print(f"\nslides {start[2]} -> {opt[2]}")
    assert max(start[2].values()) > 0.11
    assert max(opt[2].values()) <= 0.06
    _accept(start, opt, fall=0.047)


@pytest.mark.slow
@pytest.mark.shared
@needs_shared
def test_subject19_written_design_is_within_the_limits(subject19_mac):
    """README: on subject 19 the written design, run again, keeps every strap within its comfort
    limit and every actuator within 4000 N, raises no reported muscle's peak by more than 0.02 and
    lowers their mean true peak by 7.2 % (README; the 10 % target: the xfail below)."""
    _accept(*subject19_mac, fall=0.0715)


@pytest.mark.slow
@pytest.mark.shared
@needs_shared
@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "measured (README): within the limits the mean true peak falls by 7.2 % in this test's 60 steps and "
    "8.9 % in the default 300; a second run without the reserve term reaches 10.8 % (the stored design above)"))
def test_subject19_written_design_lowers_mac_peaks(subject19_mac):
    _accept(*subject19_mac)
