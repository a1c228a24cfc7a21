"""`exojax sweep`: bad specs, rows against one-by-one `exojax run`, resume after SIGKILL, Ray == local.

One small MAC sweep (2 x 3 grid, dt 2 ms, 0.3 s lead-in, chunks of 2) is shared by the tests, so
the batched case function compiles once per process.
"""
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from exojax.cli import main

GRID = "strap.femur.k.0=8e4:3.2e5:3:log,geometry.femur_length=-0.01:0.01:2"
HUMAN = ["--dt", "0.002", "--lead-in", "0.3"]
SWEEP = ["sweep", "--grid", GRID, "--chunk", "2", "--no-plots"] + HUMAN
N_CHUNKS = 3


def read(path):
    from exojax.studies.sweep import read_table
    return read_table(path)


def assert_same_table(t, ref, rtol):
    """Every column of ref in t: floats to rtol, the others exactly."""
    for key, r in ref.items():
        if r.dtype.kind == "f":
            np.testing.assert_allclose(t[key], r, rtol=rtol, atol=0, err_msg=key)
        else:
            assert list(t[key]) == list(r), key


def run_error(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    return rc, err


@pytest.mark.parametrize("args, problem", [
    (["--grid", "strap.femur.q.0=1:2:2"], "unknown design parameter 'strap.femur.q.0'"),
    (["--grid", "strap.femur.k.0=2e5:1e5:2"], "reversed range"),
    (["--grid", "strap.femur.k.0=1e5:1e5:3"], "empty range"),
    (["--grid", "strap.femur.k.0=1e5:2e5:0"], "count must be positive"),
    (["--samples", "0", "--ranges", "strap.femur.k.0=1e5:2e5"], "count must be positive"),
    (["--grid", "mass.femur=-1:3:2"], "outside the parameter's physical bounds"),
    (["--grid", "strap.femur.k.0=1e5:1e6:200:log,strap.tibia.k.0=1e5:1e6:100:log"], "more than the limit"),
    (["--grid", "strap.femur.k.0=1e4:1e6:4"], "outside the parameter's physical bounds 20000:1e+06"),
    (["--grid", "strap.femur.k.0=1e5:2e5:2", "--knee-weight", "-1"], "knee weight must be >= 0"),
    (["--grid", "strap.femur.k.0=1e5:2e5:2", "--reserve-weight", "0"], "reserve weight must be positive"),
    (["--grid", "strap_sites"], "a design-space family goes with --samples and --ranges"),
    (["--samples", "4", "--ranges", "strap_sites,strap_site.femur.1=-0.8:-0.5"], "'strap_site.femur.1' given twice"),
    (["--samples", "4", "--ranges", "strap_sites", "--seed", "-1"], "seed must be >= 0, got -1"),
])
def test_bad_spec_one_line_exit_2_nothing_written(tmp_path, capsys, args, problem):
    out = tmp_path / "sweep"
    rc, err = run_error(capsys, ["sweep", "--out", str(out)] + args)
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith("exojax: error: --") and problem in err[0], err
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("out, problem", [("file.txt", "names an existing file"),
                                          ("file.txt/sub", "file.txt is a file")])
def test_out_that_cannot_be_a_directory(tmp_path, capsys, out, problem):
    (tmp_path / "file.txt").write_text("x")
    rc, err = run_error(capsys, ["sweep", "--out", str(tmp_path / out), "--grid", "strap.femur.k.0=1e5:2e5:2"])
    assert rc == 2 and len(err) == 1 and err[0].startswith(f"exojax: error: {tmp_path / out}: "), err
    assert problem in err[0] and [p.name for p in tmp_path.iterdir()] == ["file.txt"]


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "sweep"
    assert main(SWEEP + ["--out", str(out)]) == 0
    return out, read(out / "sweep.parquet")


def test_table_has_every_design_and_metric(local):
    out, t = local
    assert len(t["design_id"]) == 6 and sorted(t["design_id"]) == list(range(6))
    k = np.unique(t["strap.femur.k.0"])
    np.testing.assert_allclose(k, [8e4, 1.6e5, 3.2e5], rtol=1e-12)     # log spacing
    np.testing.assert_allclose(np.unique(t["geometry.femur_length"]), [-0.01, 0.01], rtol=1e-12)
    for col in ("peak_activation.recfem", "peak_knee_jrf_N", "peak_strap_force_N.femur_l.fore_aft",
                "peak_strap_force_N.femur_l.magnitude", "peak_strap_displacement_m.tibia_l.magnitude",
                "static_optimization.max_residual_Nm", "comfort_excess.strap.femur_l"):
        assert np.all(np.isfinite(t[col].astype(float))), col
    csv = (out / "sweep.csv").read_text().splitlines()
    assert len(csv) == 7 and csv[0].split(",")[0].strip('"') == "design_id"
    assert len(list((out / "chunks").glob("*.parquet"))) == N_CHUNKS


def test_different_spec_in_same_out_is_refused(local, capsys):
    out, _ = local
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    rc, err = run_error(capsys, ["sweep", "--grid", "strap.femur.k.0=1e5:2e5:2", "--out", str(out)] + HUMAN)
    assert rc == 2 and len(err) == 1 and "different sweep" in err[0], err
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == before


def test_rows_match_exojax_run_one_by_one(local, tmp_path):
    """5 random rows recomputed with `exojax run --case mac --design` match the table (1e-6)."""
    from exojax.exo.design import default_design
    from exojax.studies.sweep import flatten
    from exojax.studies.sweep_spec import design_overrides
    _, t = local
    names = ["strap.femur.k.0", "geometry.femur_length"]
    rows = np.random.default_rng(0).choice(len(t["design_id"]), 5, replace=False)
    for i in rows:
        path = tmp_path / f"design{i}.json"
        path.write_text(json.dumps(design_overrides(default_design(), names, [t[n][i] for n in names])))
        out = tmp_path / f"run{i}"
        assert main(["run", "--case", "mac", "--design", str(path), "--out", str(out)] + HUMAN) == 0
        ref = flatten(json.loads((out / "summary.json").read_text())["cases"]["mac"])
        assert len(ref) > 30
        for key, v in ref.items():
            np.testing.assert_allclose(float(t[key][i]), v, rtol=1e-6, atol=1e-9, err_msg=key)


def test_diverged_designs_are_flagged_as_exojax_run_refuses_them(local, tmp_path, capsys):
    """A design whose simulation blows up (tibia cuff damping 1500 N s/m at the 2 ms step of
    these tests: explicit damping past its stability limit) is a row with diverged = true and
    comfort_ok = false, and a warning counts it; `exojax run` of the same design stops with its
    divergence error. The stable design's row is finite and not flagged."""
    out = tmp_path / "sweep"
    argv = ["sweep", "--grid", "strap.tibia.c.0=400:1500:2", "--chunk", "2", "--no-plots", *HUMAN]
    assert main(argv + ["--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "exojax: warning: 1 of the 2 designs computed diverged" in err, err
    t = read(out / "sweep.parquet")
    by_c = dict(zip(t["strap.tibia.c.0"].astype(float), range(2)))
    ok, bad = by_c[400.0], by_c[1500.0]
    assert list(t["diverged"][[ok, bad]]) == [False, True]
    assert not t["comfort_ok"][bad] and np.isnan(float(t["comfort_excess.strap.tibia_l"][bad]))
    assert np.isfinite(float(t["peak_activation.recfem"][ok]))
    design = tmp_path / "c1500.json"
    design.write_text(json.dumps({"strap": {"tibia": {"c": [1500.0, 40.0, 40.0]}}}))
    rc, lines = run_error(capsys, ["run", "--case", "mac", "--design", str(design), "--out", str(tmp_path / "run"), *HUMAN])
    errors = [line for line in lines if line.startswith("exojax: error:")]
    assert rc == 2 and len(errors) == 1 and "simulation diverged" in errors[0], lines


def test_sigkill_mid_sweep_then_rerun_skips_finished_chunks(local, tmp_path):
    out = tmp_path / "sweep"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "exojax.cli"] + SWEEP + ["--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    chunks = out / "chunks"
    deadline = time.time() + 600
    while time.time() < deadline and proc.poll() is None and not list(chunks.glob("*.parquet")):
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = {p.name: p.stat().st_mtime_ns for p in chunks.glob("*.parquet")}
    assert 1 <= len(done) < N_CHUNKS, "the kill should land between the first and the last chunk"
    assert not (out / "sweep.parquet").exists()
    assert main(SWEEP + ["--out", str(out)]) == 0
    runs = json.loads((out / "sweep.json").read_text())["runs"]
    assert len(runs) == 1 and runs[0]["computed"] == N_CHUNKS - len(done)
    assert runs[0]["skipped"] == len(done)
    assert {p.name: p.stat().st_mtime_ns for p in chunks.glob("*.parquet") if p.name in done} == done
    t = read(out / "sweep.parquet")
    assert_same_table(t, local[1], rtol=1e-12)


def test_unreadable_chunk_is_computed_again(local, tmp_path, capsys):
    out = tmp_path / "sweep"
    shutil.copytree(local[0], out)
    damaged = out / "chunks" / "mac-00001.parquet"
    damaged.write_bytes(damaged.read_bytes()[:100])
    assert main(SWEEP + ["--out", str(out)]) == 0
    assert f"exojax: warning: {damaged}: unreadable chunk table" in capsys.readouterr().err
    run = json.loads((out / "sweep.json").read_text())["runs"][-1]
    assert run["computed"] == 1 and run["skipped"] == N_CHUNKS - 1
    t = read(out / "sweep.parquet")
    assert_same_table(t, local[1], rtol=1e-12)


def test_ray_two_workers_equals_local(local, tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        out = tmp_path / "sweep"
        assert main(SWEEP + ["--out", str(out), "--ray-address", "auto"]) == 0
    finally:
        ray.shutdown()
    t = read(out / "sweep.parquet")
    assert_same_table(t, local[1], rtol=1e-9)


def test_resume_with_another_chunk_size_is_refused(local, capsys):
    out, _ = local
    argv = [a if a != "2" else "3" for a in SWEEP]     # --chunk 2 -> --chunk 3
    rc, err = run_error(capsys, argv + ["--out", str(out)])
    assert rc == 2 and len(err) == 1 and "started with --chunk 2" in err[0], err


def test_resume_of_an_older_table_format_is_refused(local, tmp_path, capsys):
    """A sweep directory whose chunks were written by an exojax with other columns (no
    table_format in its manifest: before the diverged column) is refused, untouched, rather than
    failing to concatenate the tables after computing the missing chunks."""
    out = tmp_path / "old"
    shutil.copytree(local[0], out)
    manifest = json.loads((out / "sweep.json").read_text())
    del manifest["table_format"]
    (out / "sweep.json").write_text(json.dumps(manifest))
    (out / "chunks" / "mac-00001.parquet").unlink()
    before = sorted((p.name, p.stat().st_mtime_ns) for p in out.rglob("*"))
    rc, err = run_error(capsys, SWEEP + ["--out", str(out)])
    assert rc == 2 and len(err) == 1 and "holds chunk tables of format 1" in err[0], err
    assert sorted((p.name, p.stat().st_mtime_ns) for p in out.rglob("*")) == before


def test_latin_hypercube_and_random_samples():
    """LHS puts exactly one sample in each of N equal strata of every range (log strata for log
    ranges); random samples stay in range; both are reproducible from the seed."""
    from exojax.studies.sweep_spec import make_spec
    ranges = "strap.femur.k.0=2e4:1e6:log,geometry.femur_length=-0.03:0.03"
    lhs = make_spec(ranges=ranges, samples=50, sampling="lhs", seed=3).values()
    u = np.stack([(np.log(lhs[:, 0]) - np.log(2e4)) / (np.log(1e6) - np.log(2e4)), (lhs[:, 1] + 0.03) / 0.06], 1)
    for j in range(2):
        assert sorted(np.floor(u[:, j] * 50).astype(int)) == list(range(50))
    np.testing.assert_array_equal(lhs, make_spec(ranges=ranges, samples=50, sampling="lhs", seed=3).values())
    assert not np.array_equal(lhs, make_spec(ranges=ranges, samples=50, sampling="lhs", seed=4).values())
    rnd = make_spec(ranges=ranges, samples=200, sampling="random", seed=1).values()
    assert rnd.shape == (200, 2) and rnd[:, 0].min() >= 2e4 and rnd[:, 0].max() <= 1e6
    assert abs(rnd[:, 1]).max() <= 0.03


def test_pareto_front_against_brute_force():
    from exojax.report.sweep_plots import pareto_front
    rng = np.random.default_rng(5)
    x, y = rng.random(300), rng.random(300)
    dominated = [(np.any((x <= x[i]) & (y <= y[i]) & ((x < x[i]) | (y < y[i])))) for i in range(300)]
    assert set(pareto_front(x, y)) == {i for i in range(300) if not dominated[i]}


def test_sweep_figures(local, tmp_path):
    from exojax.report.sweep_plots import sweep_figures
    from exojax.studies.sweep_spec import make_spec
    _, t = local
    paths = sweep_figures(tmp_path, t, make_spec(grid=GRID))
    names = {p.name for p in paths}
    assert {"metrics_vs_strap.femur.k.0.png", "metrics_vs_geometry.femur_length.png",
            "heatmap_mac_peak_activation_max.png", "tradeoff_activation_vs_strap.png"} <= names
    assert all(p.stat().st_size > 10_000 for p in paths)


def test_bench_bad_input_one_line(capsys, tmp_path):
    (tmp_path / "file.txt").write_text("x")
    for args, line in (
            (["--batches", "16,0"], "--batches: batch sizes must be positive, got '16,0'"),
            (["--sections", "step,speed"], "--sections: unknown section 'speed' (choose from throughput, step, "
                                           "naive, noexo, cache, gradient, recruitment)"),
            (["--out", str(tmp_path)], f"{tmp_path}: results file names a directory"),
            (["--out", str(tmp_path / "file.txt" / "r.md")],
             f"{tmp_path / 'file.txt' / 'r.md'}: cannot write the results file: {tmp_path / 'file.txt'}: output "
             "directory names an existing file")):
        rc, err = run_error(capsys, ["bench"] + args)
        assert rc == 2 and err == [f"exojax: error: {line}"], err
    assert [p.name for p in tmp_path.iterdir()] == ["file.txt"]


def test_unreachable_ray_address_one_line(tmp_path, capsys):
    """ray.init retries an address where nothing listens for minutes; exojax says so at once."""
    pytest.importorskip("ray")
    out = tmp_path / "sweep"
    rc, err = run_error(capsys, ["sweep", "--out", str(out), "--grid", "strap.femur.k.0=1e5:2e5:2",
                                 "--ray-address", "127.0.0.1:1"])
    err = [e for e in err if e.startswith("exojax: error:")]
    assert rc == 2 and len(err) == 1 and err[0].startswith(
        "exojax: error: --ray-address: cannot connect to Ray at '127.0.0.1:1'"), err
    assert not out.exists()


def test_ranges_of_design_space_families():
    """--ranges with families samples every parameter of each within the bounds and scale that
    models/design_space.json gives it (read here independently); 'all' is every family."""
    from exojax.studies.sweep_spec import DESIGN_SPACE, make_spec
    fams = json.loads(DESIGN_SPACE.read_text())["families"]
    expect = {}
    for fam in fams.values():
        for name, b in fam["params"].items():
            lo, hi = np.atleast_1d(b["lower"]), np.atleast_1d(b["upper"])
            comps = b.get("components", range(len(lo)) if np.ndim(b["lower"]) else [None])
            for i, c in enumerate(comps):
                expect[name if c is None else f"{name}.{c}"] = (lo[i], hi[i], fam["scale"] == "log")
    spec = make_spec(ranges="all", samples=40, seed=2)
    assert {p.name: (p.lo, p.hi, p.log) for p in spec.params} == expect and len(expect) == 25
    v = spec.values()
    lo, hi = np.array([expect[p.name][:2] for p in spec.params]).T
    assert v.shape == (40, 25) and np.all(v >= lo) and np.all(v <= hi)
    two = make_spec(ranges="strap_sites, geometry.femur_length=-0.01:0.01", samples=5)
    assert [p.name for p in two.params] == ["strap_site.femur.1", "strap_site.tibia.1", "geometry.femur_length"]
