"""The PNG writers draw with matplotlib's object API: each writes a PNG, and importing
the package (its CLI and plots included) chooses no backend and loads no pyplot."""

import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from png_file import is_png

from helmetopt.io.plots import (
    plot_drop,
    plot_force_stroke,
    plot_history,
    plot_location_bars,
    plot_metrics,
    plot_neck_certification,
    plot_ocp_force,
    plot_schedule,
)

ROOT = Path(__file__).resolve().parent.parent


def test_every_plot_writes_a_png(tmp_path):
    stroke = np.linspace(0.0, 0.04, 20)
    plot_schedule(tmp_path / "schedule.png", {"a": (stroke, 1e-5 * np.sqrt(0.04 - stroke))})
    plot_force_stroke(tmp_path / "force.png", {"a": (stroke, 1e3 * stroke)}, {"target": 20.0})
    plot_history(tmp_path / "history.png", [{"iteration": i, "objective": 1.0 / (i + 1)} for i in range(5)])
    plot_metrics(tmp_path / "metrics.png", ["t1", "t2"], {"hic": [1.0, 2.0]}, {"hic": [0.5, 1.0]})
    time_s = np.linspace(0.0, 0.2, 50)
    response = SimpleNamespace(time_s=time_s, rotation_rad=np.sin(20 * time_s), oc_moment_N_m=50 * np.sin(20 * time_s))
    corridor = {
        "peak_rotation_deg": (60, 80),
        "peak_rotation_time_ms": (50, 70),
        "rotation_zero_time_ms": (110, 140),
        "peak_moment_N_m": (40, 60),
        "peak_moment_time_ms": (50, 70),
        "moment_zero_time_ms": (110, 140),
    }
    reports = [
        {"response": response, "corridor": corridor, "mode": mode, "pendulum_speed_m_s": 7.0, "inside_corridor": True}
        for mode in ("flexion", "extension")
    ]
    plot_neck_certification(tmp_path / "neck.png", reports)
    pulse = np.sin(np.pi * np.minimum(time_s / 0.01, 1.0))
    plot_drop(tmp_path / "rigid_drop.png", time_s, 3e3 * pulse, 60 * pulse, 0.04 * pulse, None, 3e3, "rigid")
    bars = {"a": {"damage": [0.5, 0.4]}, "b": {"damage": [0.6, 0.3]}}
    plot_location_bars(tmp_path / "bars.png", ["A (facemask)", "C (shell)"], bars, ["damage"], "bars")
    plot_ocp_force(tmp_path / "ocp.png", np.linspace(0, 0.01, 5), [1e3, 2e3, 2e3, 1e3], 1.5e3, 0.011, "ocp")
    for name in ("schedule", "force", "history", "metrics", "neck", "rigid_drop", "bars", "ocp"):
        assert is_png(tmp_path / f"{name}.png"), name


def test_importing_the_package_sets_no_matplotlib_state():
    code = (
        "import sys, matplotlib\n"
        "before = matplotlib.rcParams._get_backend_or_none()\n"
        "import helmetopt, helmetopt.cli, helmetopt.cli.sweep, helmetopt.io.plots\n"
        "assert matplotlib.rcParams._get_backend_or_none() == before, matplotlib.rcParams._get_backend_or_none()\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
        "import jax\n"
        "assert jax.config.jax_enable_x64  # the one documented global switch\n"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 0, result.stderr
