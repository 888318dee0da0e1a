"""rgb_array frames: the true temperature field, the target isotherms, the vehicles and their tracks."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

GRID = 60


def render_frame(env) -> np.ndarray:
    pts = [p for path in env.paths.values() for p in path]
    uav_path = getattr(env, "uav_path", [])
    pts += list(uav_path)
    xs, ys = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
    cx, cy = env.centre()
    x0, x1 = min(xs.min(), cx), max(xs.max(), cx)
    y0, y1 = min(ys.min(), cy), max(ys.max(), cy)
    pad = 0.15 * max(x1 - x0, y1 - y0, 1.0)
    gx, gy = np.meshgrid(np.linspace(x0 - pad, x1 + pad, GRID), np.linspace(y0 - pad, y1 + pad, GRID))
    field = env.true_field(gx, gy)
    fig, ax = plt.subplots(figsize=(6, 5), dpi=80)
    try:
        if field is not None:
            im = ax.pcolormesh(gx, gy, field, cmap="coolwarm", shading="auto")
            fig.colorbar(im, ax=ax, label="true temperature [°C]")
            levels = sorted(set(round(t, 6) for t in env.T_target.values()))
            ax.contour(gx, gy, field, levels=levels, colors="k", linewidths=1.0, linestyles="--")
        for name, path in env.paths.items():
            p = np.array(path)
            ax.plot(p[:, 0], p[:, 1], lw=1.2, label=name)
            ax.plot(p[-1, 0], p[-1, 1], "o", ms=5)
        if uav_path:
            p = np.array(uav_path)
            ax.plot(p[:, 0], p[:, 1], "k-", lw=0.8, label=getattr(env, "uav", "uav"))
            ax.plot(p[-1, 0], p[-1, 1], "k^", ms=6)
        ax.plot(cx, cy, "k+", ms=10)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal")
        ax.set_title(f"{env.scenario.name}  t = {env.master.time:.0f} s")
        ax.legend(loc="upper right", fontsize=7)
        fig.tight_layout()
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy()
    finally:
        plt.close(fig)
