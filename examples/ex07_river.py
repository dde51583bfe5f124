"""Example 7: a boat crossing a river (the Navigation HJB with a drift).

Problem. A river channel ``0 ≤ x ≤ W = 2`` (across) × ``0 ≤ y ≤ 6`` (along)
flows in +y with the parabolic current ``f(x) = (0, c · 4x(W − x)/W²)``
(c = 1 m/s in mid-channel, 0 at the banks). A boat with dynamics
``dx = (f(x) + u) dt + σ dω`` (σ² = 0.1 per axis, G = B = I), time cost q = 1
and control cost ``½|u|²`` (R = I) leaves from ``x0 = (0.2, 3)`` on the near
bank for the dock on the far bank, ``[1.8, 2] × [2.8, 3.2]`` (φ = 0); touching
a bank anywhere else or leaving the reach through its ends costs φ = 10.
:meth:`~femnav.NavigationProblem.from_dynamics` finds λ = σ²R = 0.1 from
``λ G R⁻¹ Gᵀ = B Σ_ε Bᵀ`` and Ψ = exp(−V/λ) solves

    0 = −(q/λ) Ψ + f·∇Ψ + ½ σ² ΔΨ,   Ψ = exp(−φ/λ) on the boundary.

Physics. y does not appear in the Hamiltonian ``q + ½|u|² + p·(f + u)``, so
along a noise-free optimal path ``p_y`` and hence ``u_y = −p_y`` are constant:
the boat holds a fixed upstream heading component that cancels the
time-averaged current it meets while crossing, instead of fighting the local
current. Without current ``u_y = 0`` and the path is straight across. The
current's field must therefore turn the optimal heading upstream (negative
``u_y``), by about ``atan(c̄/u_x)`` with c̄ ≈ 2c/3 the mean of the profile.

Named results (``FEMNAV_EXAMPLES_COARSE=1``: h = 0.08, else h = 0.04), each a
pair ``(without current, with current)`` where it makes sense:
``V_START``; ``HEADING_DEG`` (angle of u*(x0) from straight across, positive
upstream); ``PREDICTED_HEADING_DEG`` (``atan(c̄/u_x)`` with the field's u_x
at x0 and c̄ = 2c/3); ``UY_TRACK`` (mean and std of u_y along the noise-free
closed-loop track — std ≪ mean: conserved); ``MEAN_CURRENT_TRACK`` (time
average of the current met along the track); ``UPSTREAM_SHIFT`` (largest
upstream displacement of the −∇V gradient path, i.e. of the heading lines);
``TRACK_ARRIVAL`` (where the closed-loop track reaches the dock);
``TRACK_PARTS``; ``CERTIFICATE`` (:func:`femnav.paths.certify` at
``CERT_STARTS`` with current: closed-loop cost vs V, Feynman–Kac Ψ vs Ψ_h);
all of them as plain numbers in ``RESULTS``.

Run ``python examples/ex07_river.py`` for ``FIGURES/ex07_river.png``. (``FIGURES``: ``--figures DIR``,
default ``./femnav_figures``)
"""

import os
from pathlib import Path

import numpy as np

import femnav as fn
from femnav.paths import certify, descend, trajectory

HERE = Path(__file__).resolve().parent
COARSE = os.environ.get("FEMNAV_EXAMPLES_COARSE", "") not in ("", "0")
H = 0.08 if COARSE else 0.04
N_PATHS = 400 if COARSE else 2000

W, LENGTH, Y_DOCK, C = 2.0, 6.0, 3.0, 1.0
SIGMA2, R_COST, Q = 0.1, 1.0, 1.0
X0 = np.array([0.2, Y_DOCK])
CERT_STARTS = np.array([[0.2, 3.0], [1.0, 2.0], [1.6, 3.0]])

WORLD = fn.World(fn.box((0, 0), (W, LENGTH)),
                 goals={"dock": fn.rectangle((W - 0.2, Y_DOCK - 0.2), (W, Y_DOCK + 0.2))})


def current(c):
    """The current ``f : (N, 2) -> (N, 2)`` of mid-channel speed ``c``."""
    return lambda x: np.c_[np.zeros(len(x)), c * 4 * x[:, 0] * (W - x[:, 0]) / W**2]


def problem(c):
    return fn.NavigationProblem.from_dynamics(
        WORLD, f=current(c) if c else None, G=np.eye(2), B=np.eye(2), noise_cov=SIGMA2,
        R=R_COST, q=Q, costs={"dock": 0.0, "wall": 10.0})


PROBLEMS = (problem(0.0), problem(C))
FIELDS = tuple(fn.solve(p, h=H) for p in PROBLEMS)
LAM = PROBLEMS[1].lam
V_START = tuple(float(f.value(X0)) for f in FIELDS)
_U0 = [f.control(X0) for f in FIELDS]
HEADING_DEG = tuple(float(np.degrees(np.arctan2(-u[1], u[0]))) for u in _U0)
PREDICTED_HEADING_DEG = float(np.degrees(np.arctan2(2 * C / 3, _U0[1][0])))
GRADIENT_PATHS = tuple(descend(f, X0) for f in FIELDS)
UPSTREAM_SHIFT = tuple(float(Y_DOCK - p.path[:, 1].min()) for p in GRADIENT_PATHS)
TRACKS = tuple(trajectory(f, X0) for f in FIELDS)
TRACK_PARTS = tuple(t.part for t in TRACKS)
TRACK_ARRIVAL = tuple(t.path[-1] for t in TRACKS)
_uy = [f.control(t.path[:-1])[:, 1] for f, t in zip(FIELDS, TRACKS)]
UY_TRACK = tuple((float(u.mean()), float(u.std())) for u in _uy)
_t = TRACKS[1]
MEAN_CURRENT_TRACK = float(np.sum(current(C)(_t.path[:-1])[:, 1] * np.diff(_t.time))
                           / _t.time[-1])
CERTIFICATE = certify(FIELDS[1], CERT_STARTS, n_paths=N_PATHS, seed=0, dt=0.004)

RESULTS = {
    "lam": LAM, "V_start_calm": V_START[0], "V_start_current": V_START[1],
    "heading_deg_calm": HEADING_DEG[0], "heading_deg_current": HEADING_DEG[1],
    "predicted_heading_deg": PREDICTED_HEADING_DEG,
    "upstream_shift_calm": UPSTREAM_SHIFT[0], "upstream_shift_current": UPSTREAM_SHIFT[1],
    "uy_mean_calm": UY_TRACK[0][0], "uy_mean_current": UY_TRACK[1][0],
    "uy_std_current": UY_TRACK[1][1], "mean_current_track": MEAN_CURRENT_TRACK,
    "tracks_reaching_dock": float(np.mean([p == "dock" for p in TRACK_PARTS])),
    "cert_value": CERTIFICATE.value.tolist(), "cert_mean_cost": CERTIFICATE.mean_cost.tolist(),
    "cert_stderr": CERTIFICATE.cost_stderr.tolist(), "cert_psi": CERTIFICATE.psi.tolist(),
    "cert_psi_mc": CERTIFICATE.psi_mc.tolist(), "cert_psi_stderr": CERTIFICATE.psi_stderr.tolist(),
}


def plot(path):
    """V with and without current, heading lines (−∇V) and closed-loop tracks."""
    import matplotlib.pyplot as plt

    from femnav.io import save_figure

    x, y = np.linspace(0, W, 81), np.linspace(0, LENGTH, 241)
    X, Y = np.meshgrid(x, y)
    pts = np.c_[X.ravel(), Y.ravel()]
    fig, axes = plt.subplots(1, 2, figsize=(9, 8), sharey=True)
    for ax, f, c, gp, tr, hd in zip(axes, FIELDS, (0.0, C), GRADIENT_PATHS, TRACKS,
                                    HEADING_DEG):
        V = f.value(pts).reshape(X.shape)
        im = ax.contourf(X, Y, np.minimum(V, 6), levels=24, cmap="viridis")
        ax.contour(X, Y, V, levels=np.arange(0.25, 6, 0.25), colors="w", linewidths=0.4)
        if c:
            q = np.c_[np.full(7, 0.0), np.linspace(0.5, 5.5, 7)]
            for xi in np.linspace(0.25, W - 0.25, 5):
                q[:, 0] = xi
                v = current(c)(q)
                ax.quiver(q[:, 0], q[:, 1], v[:, 0], v[:, 1], color="w", scale=6, width=0.006,
                          alpha=0.8)
        ax.plot(*gp.path.T, "r-", lw=2, label="−∇V path (heading)")
        ax.plot(*tr.path.T, "k--", lw=2, label="closed-loop track")
        ax.add_patch(plt.Rectangle((W - 0.2, Y_DOCK - 0.2), 0.2, 0.4, color="lime"))
        ax.plot(*X0, "ko")
        ax.set_title(f"c = {c:g}: heading {hd:+.1f}° upstream", fontsize=10)
        ax.set_xlabel("x (across) [m]")
        ax.set_aspect("equal")
    axes[0].set_ylabel("y (along, flow +y) [m]")
    axes[1].legend(loc="lower right", fontsize=8)
    fig.colorbar(im, ax=axes, shrink=0.7, label="V (clipped at 6)")
    save_figure(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    from femnav.io import figure_dir

    out = figure_dir()  # --figures DIR; the gallery: --figures examples/figures
    plot(out / "ex07_river.png")
    print(f"h={H}, λ={LAM:g}; V(x0) without / with current: {np.round(V_START, 4)}")
    print(f"heading at x0: {HEADING_DEG[0]:+.2f}° / {HEADING_DEG[1]:+.2f}° upstream "
          f"(predicted atan(c̄/u_x) = {PREDICTED_HEADING_DEG:.1f}°)")
    print(f"u_y along the track (mean, std): {np.round(UY_TRACK, 4)}; "
          f"mean current met {MEAN_CURRENT_TRACK:.3f}")
    print(f"upstream shift of the −∇V path: {np.round(UPSTREAM_SHIFT, 3)}")
    print(f"tracks end at {TRACK_PARTS}: {np.round(TRACK_ARRIVAL, 3).tolist()}")
    print(CERTIFICATE)
