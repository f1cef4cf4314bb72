"""Each plot writes a non-empty PNG from a realistic fake run and closes its figure."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import matplotlib.colors as mcolors
import matplotlib.image as mpimg
import matplotlib.pyplot as plt
import numpy as np

import orchestrator
from orchestrator.results.plots import plot_contact_force, plot_force_histogram, plot_uplift
from orchestrator.results.stats import contact_statistics, lowpass_zero_phase

SPAN_M = 50.0
DROPPER_SPACING_M = 6.75  # docs/references/paper.md, section 2 (Fig. 6): the middle droppers
WINDOW_M = (100.0, 400.0)
FS_HZ = 1000.0


def fake_run(seed: int = 3) -> dict:
    """A 305 km/h passage: 145 N mean, a span-periodic and a dropper-periodic component,
    some broadband noise, and uplift bumps of ~60 mm as the pantograph passes each arm."""
    rng = np.random.default_rng(seed)
    v = 305.0 / 3.6
    t = np.arange(int(450.0 / v * FS_HZ)) / FS_HZ
    x = v * t
    # Amplitudes giving a filtered sigma near the paper's 38.5 N (Table 8).
    force = (145.0 + 42.0 * np.sin(2 * np.pi * x / SPAN_M + 0.4)
             + 25.0 * np.sin(2 * np.pi * x / DROPPER_SPACING_M)
             + rng.normal(0.0, 12.0, t.size))
    supports = np.arange(0.0, 451.0, SPAN_M)
    amp = 60.0 + rng.uniform(-4.0, 4.0, supports.size)
    dx = x[:, None] - supports[None, :] - 3.0
    uplift_mm = amp * np.exp(-(dx / 18.0) ** 2) - 6.0 * np.exp(-((dx + 25) / 12.0) ** 2)
    return {"t_s": t, "x_m": x, "force_N": force, "supports_m": supports,
            "uplift_mm": uplift_mm}


def pixels_of(img: np.ndarray, colour: str, alpha: float = 1.0, tol: float = 0.04) -> int:
    """How many pixels of an RGB(A) image are within tol of a named colour drawn with
    ``alpha`` over white."""
    target = alpha * np.array(mcolors.to_rgb(colour)) + (1.0 - alpha)
    return int(np.count_nonzero(np.all(np.abs(img[..., :3] - target) < tol, axis=-1)))


def draw_all(out: Path) -> list[Path]:
    run = fake_run()
    x, f = run["x_m"], run["force_N"]
    filt = lowpass_zero_phase(f, FS_HZ, 20.0)
    stats = contact_statistics(run["t_s"], x, f, WINDOW_M, 20.0)
    win = (x >= WINDOW_M[0]) & (x <= WINDOW_M[1])
    return [
        plot_contact_force(out / "contact_force.png", x, f, filt, SPAN_M, WINDOW_M,
                           "paper, 305 km/h: contact force", lowpass_hz=20.0),
        plot_uplift(out / "uplift.png", x, run["uplift_mm"], run["supports_m"], WINDOW_M,
                    title="paper, 305 km/h: uplift at the registration arms"),
        plot_force_histogram(out / "force_histogram.png", filt[win], stats,
                             title="paper, 305 km/h: filtered contact force, spans 3-8"),
        plot_uplift(out / "uplift_time.png", run["t_s"], run["uplift_mm"], run["supports_m"],
                    WINDOW_M, title="paper, 305 km/h: uplift against time", time_axis=True),
    ]


def test_each_plot_writes_a_png_and_closes_its_figure(tmp_path):
    plt.close("all")
    paths = draw_all(tmp_path)
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n", p.name
        img = mpimg.imread(p)
        assert img.shape[0] > 400 and img.shape[1] > 600, p.name
        # Not just axes and text: the limit line (tab:red) is drawn in each figure.
        assert pixels_of(img, "tab:red") > 500, p.name
    # The filtered force (tab:blue) and the histogram bars (tab:blue at alpha 0.55, as
    # plots.py draws them) are really there.
    assert pixels_of(mpimg.imread(paths[0]), "tab:blue") > 5000
    assert pixels_of(mpimg.imread(paths[2]), "tab:blue", alpha=0.55) > 5000
    assert plt.get_fignums() == [], "every figure is closed after saving"


def test_plots_switch_no_backend_and_need_no_pyplot(tmp_path):
    """Drawing leaves the session's backend as it was (a user's interactive one stays) and
    does not import pyplot: in a fresh interpreter with another backend chosen."""
    code = textwrap.dedent(f"""
        import sys
        import matplotlib
        matplotlib.use("svg")
        import numpy as np
        from orchestrator.results.plots import plot_force_histogram
        f = np.random.default_rng(1).normal(150.0, 30.0, 2000)
        m, s = float(f.mean()), float(f.std())
        stats = {{"mean_N": m, "std_N": s, "stat_max_N": m + 3 * s, "stat_min_N": m - 3 * s}}
        plot_force_histogram({str(tmp_path / "h.png")!r}, f, stats)
        assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
        assert "matplotlib.pyplot" not in sys.modules
    """)
    # the child imports the same orchestrator package as this test
    root = str(Path(orchestrator.__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [root, *filter(None, [os.environ.get("PYTHONPATH")])]))
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "h.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


if __name__ == "__main__":  # python -m tests.test_results_plots OUT_DIR: look at them
    out_dir = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
    out_dir.mkdir(parents=True, exist_ok=True)
    for p in draw_all(out_dir):
        print(p)
