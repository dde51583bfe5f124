"""Example 12: a 3-link planar arm in joint space reaching a point among discs.

Problem. A planar arm with links of length ``LINKS`` = (1.0, 0.8, 0.6) on a
fixed base, joint angles q = (q₁, q₂, q₃) (q₁ absolute, q₂ and q₃ relative to
the previous link), all periodic on [−π, π). The joints move as
``dq = u dt + σ dω`` (σ² = 0.3 on each joint) with cost ``α + ½uᵀRu``,
R = λΣ⁻¹ = I, α = 0.1, λ = 0.3. The hand (the end of the last link) must reach
the disc of radius 0.15 around ``TARGET`` (φ = 0); touching any of the
workspace discs ``DISCS`` with any link costs φ = 10. The world is an
:class:`~femnav.ImplicitWorld` on the 3-torus with two user functions:

* collision: ``min over links and discs of (segment-to-centre distance − radius)``,
  a workspace distance, divided by ``LIPSCHITZ`` = √(Σᵢ ρᵢ²), ρᵢ the reach beyond
  joint i (2.4, 1.4, 0.6): moving the joints by δ moves no point of the arm by
  more than Σᵢ ρᵢ|δᵢ| ≤ LIPSCHITZ·|δ|, so this is a lower bound of the distance
  in joint space; its zero set is the collision surface the grid's
  Shortley–Weller nodes use. The rollouts limit their steps near it with the
  first-order distance d/|∇d|, which this strongly curved surface (|∇d| by central
  differences down to 0.01 on the colliding paths) can make many times larger
  than the true one: 6 of 2000 paths (48³, seed 1) collide, 5 of them by a
  full step from d ≈ 0.06 read as 0.2–1.1, against a bound of 4·10⁻⁹. Declaring
  the lower bound (``ImplicitWorld(..., lower_bounds=("discs",))``) makes the
  limits use d itself: none of 2000 (with the step floor at 10⁻¹⁰ dt; at 10⁻⁶ dt
  2, from floored steps), but the rollouts take 14× as long (659 s against 45 s
  for 2000 paths: with |∇d| ≈ 0.35 the limited steps are 8× shorter), so it is
  off here;
* goal: ``(|hand(q) − TARGET| − 0.15) / LIPSCHITZ``, likewise.

:func:`femnav.solve` solves on a 48³ periodic grid (:func:`~femnav.grid.solve_implicit`);
the feedback is ``u* = −R⁻¹∇V``.

Named results (``FEMNAV_EXAMPLES_COARSE=1``: 32³ and fewer paths): ``N_NODES``,
``SOLVE_SECONDS``, ``V_START`` (V at ``START``), ``V_COARSE`` (grid 2/3 as
fine), ``CERTIFICATE`` (closed-loop cost against V within 3 SE + |V − V_COARSE|),
``COLLISIONS`` and ``COLLISION_BOUND`` = e^{−(φ−V)/λ}, ``COLLISIONS_OK`` (within the
bound + 3 of its binomial SE), ``DESCENT`` (the gradient
path from START: its end part and length). All as plain numbers in ``RESULTS``.

Run ``python examples/ex12_arm.py`` for ``FIGURES/ex12_arm.png``. (``FIGURES``:
``--figures DIR``, default ``./femnav_figures``)
"""

import os
import time

import numpy as np

import femnav as fn
from femnav.paths import certify

COARSE = os.environ.get("FEMNAV_EXAMPLES_COARSE", "") not in ("", "0")
N_AXIS = 32 if COARSE else 48
N_PATHS = 300 if COARSE else 2000

LINKS = np.array([1.0, 0.8, 0.6])
REACH = float(LINKS.sum())
LIPSCHITZ = float(np.sqrt(np.sum(np.cumsum(LINKS[::-1])[::-1] ** 2)))  # √(2.4² + 1.4² + 0.6²)
DISCS = (((1.1, 1.0), 0.3), ((-0.4, 1.5), 0.35), ((1.0, -1.1), 0.3), ((-1.5, -0.5), 0.3))
TARGET, TARGET_R = np.array([-1.3, 0.7]), 0.15
SIGMA2, LAM, ALPHA, HIT = 0.3, 0.3, 0.1, 10.0
START = np.array([-0.25, 0.05, 1.82])  # the hand at (1.72, 0.19), 0.53 from the discs


def joints(q):
    """Joint positions ``(N, 4, 2)`` (base, elbows, hand) of angles ``q : (N, 3)``."""
    a = np.cumsum(q, axis=1)
    steps = LINKS * np.stack([np.cos(a), np.sin(a)], axis=-1).transpose(2, 0, 1)  # (2, N, 3)
    pts = np.cumsum(steps, axis=2).transpose(1, 2, 0)
    return np.concatenate([np.zeros((len(q), 1, 2)), pts], axis=1)


def _segment_distance(a, b, c):
    """Distance ``(N,)`` from the point c ``(2,)`` to the segments a–b ``(N, 2)``."""
    ab = b - a
    t = np.clip(np.einsum("nd,nd->n", c - a, ab) / np.einsum("nd,nd->n", ab, ab), 0, 1)
    return np.linalg.norm(a + t[:, None] * ab - c, axis=1)


def collision(q):
    """Smallest link-to-disc clearance over LIPSCHITZ ``(N,)`` (< 0: a link hits a disc)."""
    P = joints(q)
    out = np.full(len(q), np.inf)
    for c, r in DISCS:
        for k in range(len(LINKS)):
            out = np.minimum(out, _segment_distance(P[:, k], P[:, k + 1], np.asarray(c)) - r)
    return out / LIPSCHITZ


def reached(q):
    """Hand-to-target distance minus its radius, over LIPSCHITZ ``(N,)``."""
    return (np.linalg.norm(joints(q)[:, -1] - TARGET, axis=1) - TARGET_R) / LIPSCHITZ


WORLD = fn.ImplicitWorld(bounds=[(-np.pi, np.pi)] * 3, periodic=[True] * 3,
                         obstacles={"discs": collision}, goals={"target": reached})
PROBLEM = fn.NavigationProblem(WORLD, sigma=SIGMA2, lam=LAM, alpha=ALPHA,
                               costs={"target": 0.0, "discs": HIT})
H = 2 * np.pi / N_AXIS

_t = time.perf_counter()
FIELD = fn.solve(PROBLEM, H)
SOLVE_SECONDS = time.perf_counter() - _t
N_NODES = int(np.prod(FIELD.V.shape))
V_START = float(FIELD.value(START))
V_COARSE = float(fn.solve(PROBLEM, 1.5 * H).value(START))
DISC_TOL = abs(V_START - V_COARSE)
CERTIFICATE = certify(FIELD, START, n_paths=N_PATHS, seed=0)
_r = FIELD.simulate(START, n_paths=N_PATHS, seed=1)
COLLISIONS = float(np.mean(_r.outcome == "collision"))
COLLISIONS_SE = float(np.sqrt(max(COLLISIONS * (1 - COLLISIONS), 1e-12) / N_PATHS))
COLLISION_BOUND = float(np.exp(-(HIT - V_START) / LAM))
COLLISIONS_OK = bool(COLLISIONS <= COLLISION_BOUND + 3 * np.sqrt(COLLISION_BOUND / N_PATHS))
DESCENT = FIELD.descend(START)

RESULTS = {
    "n_nodes": N_NODES, "unknowns": int(FIELD.info["unknowns"]), "solve_seconds": SOLVE_SECONDS,
    "V_start": V_START, "V_coarse": V_COARSE, "disc_tol": DISC_TOL,
    "cert_mean_cost": float(CERTIFICATE.mean_cost[0]),
    "cert_stderr": float(CERTIFICATE.cost_stderr[0]),
    "cert_holds": float(CERTIFICATE.holds(DISC_TOL)[0]),
    "cert_psi": float(CERTIFICATE.psi[0]), "cert_psi_mc": float(CERTIFICATE.psi_mc[0]),
    "cert_psi_stderr": float(CERTIFICATE.psi_stderr[0]),
    "collisions": COLLISIONS, "collisions_se": COLLISIONS_SE, "collision_bound": COLLISION_BOUND,
    "collisions_ok": float(COLLISIONS_OK),
    "descent_reaches_target": float(DESCENT.reason == "goal"),
    "descent_length": float(np.sum(np.linalg.norm(np.diff(DESCENT.path, axis=0), axis=1))),
}


def plot(path):
    """The arm along the gradient path in the workspace, and V on the slice q₃ = START[2]."""
    import matplotlib.pyplot as plt

    from femnav.io import save_figure

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 6))
    for c, r in DISCS:
        a1.add_patch(plt.Circle(c, r, color="0.3"))
    a1.add_patch(plt.Circle(TARGET, TARGET_R, color="lime"))
    qs = DESCENT.path[np.linspace(0, len(DESCENT.path) - 1, 12).astype(int)]
    for i, P in enumerate(joints(qs)):
        a1.plot(P[:, 0], P[:, 1], "-o", color=plt.cm.plasma(i / len(qs)), ms=3, lw=1.5)
    a1.set_aspect("equal")
    a1.set_xlim(-REACH, REACH)
    a1.set_ylim(-REACH, REACH)
    a1.set_title("workspace: the arm along the gradient path of V (dark → light)")
    g = np.linspace(-np.pi, np.pi, 121)
    A, B = np.meshgrid(g, g)
    Q = np.c_[A.ravel(), B.ravel(), np.full(A.size, START[2])]
    val = np.where(collision(Q) > 0, FIELD.value(Q), np.nan)  # free space only
    im = a2.contourf(A, B, np.clip(val, 0, HIT).reshape(A.shape), levels=np.linspace(0, HIT, 31),
                     cmap="viridis")
    a2.contour(A, B, collision(Q).reshape(A.shape), levels=[0], colors="r")
    a2.plot(*START[:2], "wo", mec="k")
    fig.colorbar(im, ax=a2, label="V")
    a2.set_xlabel("q₁")
    a2.set_ylabel("q₂")
    a2.set_title(f"V on the slice q₃ = {START[2]:g} (red: collision surface)")
    save_figure(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    from femnav.io import figure_dir

    out = figure_dir()  # --figures DIR; the gallery: --figures examples/figures
    plot(out / "ex12_arm.png")
    print(f"{N_AXIS}³ = {N_NODES} nodes ({FIELD.info['unknowns']} free), solved in "
          f"{SOLVE_SECONDS:.1f} s")
    print(f"V(START) = {V_START:.4f}; at 1.5h {V_COARSE:.4f}")
    print(CERTIFICATE)
    print(f"certificate holds (3 SE + |V_h − V_1.5h|): {CERTIFICATE.holds(DISC_TOL)}")
    print(f"collisions {COLLISIONS:.4f} ± {COLLISIONS_SE:.4f} against e^(−(φ−V)/λ) = "
          f"{COLLISION_BOUND:.2e}: within the bound + 3 SE: {COLLISIONS_OK}")
    print(f"gradient path: {DESCENT.reason}, {len(DESCENT.path)} points")
