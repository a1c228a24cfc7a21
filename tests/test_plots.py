"""Plot helpers write valid, non-trivial PNGs."""
import numpy as np
import pytest

from exojax.errors import InputError
from exojax.report.plots import plot_cases, plot_panels

PNG = b"\x89PNG\r\n\x1a\n"
X = np.linspace(0, 100, 101)


def _is_png(path):
    data = path.read_bytes()
    return data[:8] == PNG and len(data) > 5000


def test_plot_cases(tmp_path):
    path = tmp_path / "fig" / "hip.png"
    series = {"mic": np.sin(X / 16), "noexo": np.cos(X / 16), "custom": X / 100, "measured": np.sin(X / 20)}
    plot_cases(path, X, series, "hip flexion", "angle (deg)")
    assert _is_png(path)


def test_plot_panels(tmp_path):
    cases = ["noexo", "passive", "mic", "mac"]
    grf = {name: {c: np.sin(X / (10 + i + k)) for k, c in enumerate(cases)}
           for i, name in enumerate(["vertical", "fore-aft", "lateral"])}
    torques = {name: {c: np.cos(X / (12 + i + k)) for k, c in enumerate(cases)}
               for i, name in enumerate(["hip flexion", "hip adduction", "hip rotation", "knee"])}
    acts = {name: {"measured": np.abs(np.sin(X / 9 + i)), "predicted": np.abs(np.sin(X / 8 + i))}
            for i, name in enumerate(["bflh", "bfsh", "glmax", "recfem", "vaslat", "vasmed"])}
    for fname, panels, ylabel in [("grf.png", grf, "force (BW)"), ("torque.png", torques, "N m/kg"),
                                  ("act.png", acts, "activation")]:
        path = tmp_path / fname
        plot_panels(path, X, panels, fname[:-4], ylabel)
        assert _is_png(path)


def test_plot_bad_input(tmp_path):
    path = tmp_path / "bad.png"
    with pytest.raises(InputError, match="series 'mic'"):
        plot_cases(path, X, {"mic": X[:10]}, "t", "y")
    with pytest.raises(InputError):
        plot_panels(path, X, {}, "t", "y")
    assert not path.exists()
