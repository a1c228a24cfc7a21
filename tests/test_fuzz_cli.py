"""Property-based fuzzing of the commands' arguments (in-process, hypothesis, fixed seed): each
argument vector stops with one clean line, exit status 2 and nothing written, or reaches the
subject's preparation with valid options."""
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from test_fuzz import BAD_NUMBERS, fuzz


@pytest.fixture(scope="module")
def path(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz_cli") / "input"


class _Reached(BaseException):
    """Raised by a stand-in prepare(): the arguments passed every check before computing."""


def _prepare_stand_in(motion, grf, mass, model, cutoff, dt, lead_in=0.0):
    """prepare() that checks the human options it is given, then stops the command."""
    assert mass is None or (math.isfinite(mass) and mass > 0)
    assert math.isfinite(cutoff) and cutoff > 0 and 0 < dt <= 0.02
    assert math.isfinite(lead_in) and lead_in >= 0
    raise _Reached


_PATHS = ("missing.mot", ".", "file.txt", "missing.json", "out", "file.txt/sub", "a/b/c")


def _cli_root(path, name):
    root = path.parent / name
    root.mkdir(exist_ok=True)
    (root / "file.txt").write_text("x")
    return root


def _argv(root, first, args):
    """first + the drawn (option, value) pairs, the path values under root, --out root/out unless given."""
    argv = first + [str(root / a) if a in _PATHS else a for pair in args for a in pair]
    return argv + ([] if "--out" in argv else ["--out", str(root / "out")])


def _call(root, argv):
    """main(argv) with the stand-in prepare: (exit status, None where it reached the preparation;
    its error lines; whether the files under root stayed as they were)."""
    import contextlib
    import io
    from unittest import mock

    from exojax.cli import main
    from exojax.human import subject
    before = sorted(p.name for p in root.rglob("*"))
    err = io.StringIO()
    with mock.patch.object(subject, "prepare", _prepare_stand_in), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except _Reached:
            code = None
    lines = [ln for ln in err.getvalue().splitlines() if ln.startswith("exojax: error:")]
    return code, lines, sorted(p.name for p in root.rglob("*")) == before


_ARG = st.one_of(
    st.tuples(st.sampled_from(["--mass", "--dt", "--cutoff", "--lead-in", "--reserve-weight", "--knee-weight",
                               "--reserve-limit", "--knee-limit"]),
              st.one_of(st.sampled_from(BAD_NUMBERS + ("0", "-1", "1e-9", "0.001", "66", "12", "0.5")),
                        st.floats().map(repr))),
    st.tuples(st.just("--case"), st.sampled_from(["noexo", "passive", "mic", "mac", "turbo", "", "MIC"])),
    st.tuples(st.just("--recruitment"), st.sampled_from(["static", "dynamic", "Static", ""])),
    st.tuples(st.just("--lead-in"), st.sampled_from(["auto", "Auto", "-0.1", "0"])),
    st.tuples(st.sampled_from(["--motion", "--grf", "--model", "--design"]),
              st.sampled_from(["missing.mot", ".", "file.txt"])),
    st.tuples(st.sampled_from(["--out"]), st.sampled_from(["out", "file.txt", "file.txt/sub", "a/b/c"])),
    st.tuples(st.sampled_from(["--use-measured-grf", "--no-force-velocity", "--bogus", "-x"])),
)


@fuzz(60)
@given(st.lists(_ARG, max_size=5))
def test_fuzz_cli_arguments(path, args):
    """Every argument vector stops with one clean line and exit status 2 before any computation,
    or reaches the computation with values that are all valid."""
    root = _cli_root(path, "cli")
    code, lines, untouched = _call(root, _argv(root, ["run"], args))
    assert untouched, args      # nothing written
    if code is not None:
        assert code == 2 and len(lines) == 1, (args, lines)
    else:   # reached the computation: the recruitment options (last given wins) were valid too
        last = {a[0]: a[1] for a in args if len(a) == 2}
        assert float(last.get("--reserve-weight", 100)) > 0 and float(last.get("--knee-weight", 0)) >= 0
        assert last.get("--recruitment", "static") in ("static", "dynamic")
        for lim in ("--reserve-limit", "--knee-limit"):     # limits: positive, dynamic only
            assert lim not in last or (0 < float(last[lim]) < math.inf and last.get("--recruitment") == "dynamic")


_NUMBER = st.one_of(st.sampled_from(BAD_NUMBERS + ("0", "-1", "1e-9", "0.001", "0.5", "2", "66", "600")),
                    st.floats().map(repr))
_HUMAN = st.one_of(
    st.tuples(st.sampled_from(["--mass", "--dt", "--cutoff", "--lead-in", "--reserve-weight", "--knee-weight"]), _NUMBER),
    st.tuples(st.sampled_from(["--motion", "--design"]), st.sampled_from(["missing.mot", ".", "file.txt"])),
    st.tuples(st.just("--out"), st.sampled_from(["out", "file.txt", "file.txt/sub"])),
)
_INT = st.sampled_from(["-1", "0", "1", "4", "-5", "1.5", "x", ""])
# per command: (options with a number, with an integer, with a name and its values, flags; arguments
# given first, which the drawn ones then override)
_COMMANDS = {
    "optimize": (["--lr", "--clip", "--lr-factor", "--femur-limit", "--tibia-limit", "--actuator-limit",
                  "--displacement-limit", "--penalty-weight", "--muscle-rise-limit", "--temperature",
                  "--objective-reserve"], ["--steps", "--patience", "--lr-drops"],
                 {"--params": ["strap_sites", "", "straps", "strap_sites,femur_length"],
                  "--muscles": ["bfsh", "", "nope"], "--controller": ["mac", "noexo"],
                  "--objective": ["peak", "max"], "--space": ["file.txt", "missing.json"]},
                 ["--resume", "--no-compare"], []),
    "sweep": ([], ["--samples", "--seed", "--chunk"],
              {"--grid": ["strap.femur.k.0=1e5:2e5:2", "strap.femur.k.0=1e5:2e5:0", "nope=1:2:2", ""],
               "--ranges": ["strap_sites", "", "strap.femur.k.0=1e5:2e5:log", "all,"],
               "--sampling": ["lhs", "sobol"], "--controller": ["mac", "pid"], "--objective": ["peak", "max"]},
              ["--force", "--no-plots"], ["--samples", "4", "--ranges", "strap_sites"]),
    "render": (["--speed"], ["--snapshots"], {"--case": ["mac", "turbo"]}, ["--no-video", "--gif", "--straps"], []),
}


@pytest.mark.parametrize("command", list(_COMMANDS))
def test_fuzz_other_commands(path, command):
    """optimize, sweep and render: every argument vector stops with one clean line, exit status 2 and
    nothing written, or reaches the subject's preparation with valid human options."""
    numbers, ints, names, flags, first = _COMMANDS[command]
    arg = st.one_of(_HUMAN, st.tuples(st.sampled_from(numbers or ["--mass"]), _NUMBER),
                    st.tuples(st.sampled_from(ints), _INT),
                    *[st.tuples(st.just(k), st.sampled_from(v)) for k, v in names.items()],
                    st.tuples(st.sampled_from(flags)))
    root = _cli_root(path, f"cli_{command}")

    @fuzz(100)
    @given(st.lists(arg, max_size=5))
    def check(args):
        code, lines, untouched = _call(root, _argv(root, [command] + first, args))
        if code is not None:
            assert code == 2 and len(lines) == 1 and untouched, (args, lines)
        else:   # reached the preparation: the last value of each option was valid
            last = {a[0]: a[1] for a in args if len(a) == 2}
            assert last.get("--out", "out") == "out" and "" not in last.values(), args
            assert all(math.isfinite(float(last[k])) for k in numbers + ["--mass", "--dt", "--cutoff"]
                       if k in last), args
            assert all(int(last[k]) >= 0 for k in ints if k in last), args
    check()
