"""Adaptive against uniform meshes, in the same run (issue 21).

Cases:

* ``annulus``: goal disc of radius 0.05 (cost 0) inside a disc of radius 3 (wall
  cost 20), σ² = 1.5, λ = 0.7, α = 0 (and ``annulus2``: α = 2), so V ≤ 3.6 in
  the interior and the wall layer is logarithmic (φ/λ ≈ 29). V's error is
  measured against the exact solution (tests/exact.py) at 400k random points:
  area-uniform, plus 100k each in geometric bands within 0.3 of both circles;
  the max is reported over the points at least ε from the outer wall, for
  ε = 0 (the whole domain), 1e−3, 3e−3 and 1e−2. Below ε ≈ (h_b²/8R)·λ/tol
  the error is that of P1's straight chords (V wrong by λ·gap/d at distance
  d from the wall; the estimator does not see it; ``curvature_tol`` grades the
  boundary against it).
* ``maze``: the minimum-time maze (examples/ex04_minimum_time.py), V/√(2αR)
  against scikit-fmm's geodesic distance over the maze (nodes with d ≥ 0.5,
  ≥ 0.1 from every wall, √(2αR)·d ≤ 0.9 φ_wall), for λ = 0.16 … 0.0025.

Printed per mesh: unknowns, seconds, the estimate, the errors. ``uptime``
before and after.

* ``maze_same``: target 3 — per λ a fine uniform reference (270k–540k unknowns)
  splits the error of V/c against d into the continuous problem's own (V − c·d =
  −λ log A, which no mesh removes) and the mesh's (|V − V_ref|/(c·d)); adaptive
  (per ``--norms``) against uniform at one number of unknowns (``--target``).
* ``corridor_dt``: the rollouts' time-step bias in the corridor world, b =
  excess(dt) − excess(dt/2) at dt = 0.005 on uniform and adaptive meshes (8000
  paths), pooled over the meshes (per mesh it is noise); ``corridor``: target 2 —
  the verdicts with 24k paths at dt = 0.0025, a mesh passing when its excess ≤
  3 SE + the pooled b (+ its SE).
* ``effectivity``: estimate / true max error on uniform meshes of the exact
  solutions: the annulus (α = 0, 2, 50), the elliptic annulus, the
  dynamic-range annulus (κ(b − a) = 2000) and the 3D shell.

(One file over 400 lines: the cases share the setups, exact solutions and the
measuring code, and each is one issue-21 target.)

Run:  nice python tests/benchmarks/adapt.py [--cases effectivity annulus annulus2 maze maze_same warm corridor_dt corridor]
Not collected by pytest.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [HERE, os.path.dirname(HERE)]

import femnav as fn  # noqa: E402
from exact import annulus_log_psi  # noqa: E402
from femnav.fem import solve_adaptive

A, B, LAM, S2, PHI = 0.05, 3.0, 0.7, 1.5, 20.0
EPS = (0.0, 1e-3, 3e-3, 1e-2)



def maze_setup():
    """The maze, its geodesic distance from the goal, the 0.1-grid of error points,
    α, σ², the wall cost and the maze's costs."""
    from femnav.geometry import MAZE_COSTS, maze_world
    from min_time import geodesic

    world = maze_world()
    g = np.arange(0.05, 10, 0.1)
    return (world, geodesic(world, (0.0, 0.0), 0.6, 0.01),
            np.stack(np.meshgrid(g, g), -1).reshape(-1, 2), 100.0, 2.0, MAZE_COSTS["wall"],
            MAZE_COSTS)


def maze_points(f, c, grid, d_at, phi):
    """The comparison points of ``grid`` for field ``f`` (use a fine reference, so that every
    mesh is compared on the same points): at least 0.3 from walls, d ≥ 0.5 and c·d ≤ 0.9 φ.
    Returns the points ``(K, 2)`` and their geodesic distances ``(K,)``."""
    dom = f.rollout_domain
    cells, bary = dom.locator.locate(grid)
    P, cells, bary = grid[cells >= 0], cells[cells >= 0], bary[cells >= 0]
    dw = dom.interpolate(dom.table, cells, bary)[:, 1]
    d = d_at(P)
    keep = (dw >= 0.3) & (d >= 0.5) & np.isfinite(d) & (c * d <= 0.9 * phi)
    return P[keep], d[keep]


def maze_error(f, c, grid, d_at, phi):
    """Mean and max relative error of V/c against the geodesic distance ``d_at`` on the
    points of ``grid`` at least 0.3 from walls, d ≥ 0.5 and c·d ≤ 0.9 φ."""
    P, d = maze_points(f, c, grid, d_at, phi)
    rel = np.abs(f.value(P) / c - d) / d
    return rel.mean(), rel.max()


def annulus(alpha):
    world = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})
    return fn.NavigationProblem(world, sigma=S2, lam=LAM, alpha=alpha,
                                costs={"goal": 0.0, "wall": PHI})


def annulus_points(n=200_000, seed=0):
    rng = np.random.default_rng(seed)
    r = np.r_[np.sqrt(rng.uniform(A**2, B**2, n)), B - np.geomspace(1e-5, 0.3, n // 2),
              A + np.geomspace(1e-5, 0.3, n // 2)]
    t = rng.uniform(0, 2 * np.pi, r.size)
    return np.c_[r * np.cos(t), r * np.sin(t)], r


def annulus_errors(field, x, r, kappa):
    """Max |V − V_exact| over the points ≥ ε from the wall, per ε in :data:`EPS`."""
    v = field.value(x)
    ok = np.isfinite(v)
    e = np.abs(v - (-LAM * annulus_log_psi(r, A, B, 0.0, PHI, LAM, kappa)))
    return {eps: float(np.max(e[ok & (B - r >= eps)])) for eps in EPS}


def row(label, field, seconds, errs):
    est = field.error_estimate()["estimate"]
    print(f"  {label:<26} N={field.mesh.nvertices:>7} {seconds:6.1f}s est={est:.3g} "
          + " ".join(f"e[{k:g}]={v:.3g}" for k, v in errs.items())
          + f"  eff[3e-3]={est / errs[3e-3]:.2f}", flush=True)


def run_annulus(alpha, hs, tols):
    kappa = np.sqrt(2 * alpha / (LAM * S2))
    problem = annulus(alpha)
    x, r = annulus_points()
    print(f"annulus α={alpha:g}: a={A}, b={B}, λ={LAM}, σ²={S2}, wall cost {PHI}")
    for h in hs:
        t0 = time.perf_counter()
        f = fn.solve(problem, h=h)
        row(f"uniform h={h:g}", f, time.perf_counter() - t0, annulus_errors(f, x, r, kappa))
    for h in hs:
        t0 = time.perf_counter()
        f = fn.solve(problem, h=h, goal_h=h / 8)
        row(f"uniform h={h:g} goal_h=h/8", f, time.perf_counter() - t0,
            annulus_errors(f, x, r, kappa))
    for tol in tols:
        for ct in (None, tol * 3e-3 / LAM):
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", fn.FemnavWarning)
                f = solve_adaptive(problem, 0.2, tol=tol, curvature_tol=ct, max_unknowns=600_000)
            steps = f.info["adapt"]["history"]
            lab = f"adapt tol={tol:g}" + ("" if ct is None else " curv")
            row(lab, f, time.perf_counter() - t0, annulus_errors(f, x, r, kappa))
            print("     steps (N, est):", [(s["unknowns"], round(s["estimate"], 5)) for s in steps],
                  "stopped:", f.info["adapt"]["stopped"], flush=True)


MAZE_LAMS = (0.16, 0.04, 0.01, 0.0025)


def run_maze(hs=(0.1, 0.05), budget=80_000, tau=0.03, lams=MAZE_LAMS):
    """The minimum-time maze: uniform h against adaptive (tol = √(2αR)·tau, at most
    ``budget`` unknowns), error of V/√(2αR) against the geodesic distance."""
    world, d_at, grid, alpha, s2, phi, costs = maze_setup()
    print(f"maze: α={alpha:g}, σ²={s2:g}; error of V/c against d on a 0.1-grid, d ≥ 0.5, "
          "≥ 0.3 from walls, c·d ≤ 18")

    def measure(f, c):
        return maze_error(f, c, grid, d_at, phi)

    for lam in lams:
        c = np.sqrt(2 * alpha * lam / s2)
        problem = fn.NavigationProblem(world, sigma=s2, lam=lam, alpha=alpha, costs=costs)
        for h in hs:
            t0 = time.perf_counter()
            f = fn.solve(problem, h=h)
            mean, mx = measure(f, c)
            print(f"  λ={lam:<7g} uniform h={h:<5g} N={f.mesh.nvertices:>7} "
                  f"{time.perf_counter() - t0:6.1f}s mean {mean:.2%} max {mx:.2%} "
                  f"est/c={f.error_estimate()['estimate'] / c:.3g}", flush=True)
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", fn.FemnavWarning)
            f = solve_adaptive(problem, hs[0], tol=c * tau, max_unknowns=budget, max_steps=6)
        mean, mx = measure(f, c)
        print(f"  λ={lam:<7g} adaptive tol=c·{tau:g} N={f.mesh.nvertices:>7} "
              f"{time.perf_counter() - t0:6.1f}s mean {mean:.2%} max {mx:.2%} steps "
              f"{[(s['unknowns'], round(float(s['estimate']) / c, 4)) for s in f.info['adapt']['history']]}"
              f" {f.info['adapt']['stopped']}", flush=True)


MAZE_HREF = {0.16: 0.025, 0.04: 0.025, 0.01: 0.0177, 0.0025: 0.0177}


def run_maze_same(lams=MAZE_LAMS, h0=0.1, budget=80_000, tau=0.03, target=None,
                  norms=("max", "mean")):
    """Target 3 of issue 21: adaptive against the uniform mesh with the same unknowns.

    Per λ: a fine uniform reference (h = :data:`MAZE_HREF`, 270k–540k unknowns) fixes
    the comparison points and splits each mesh's error of V/c against d into the
    continuous problem's own (the reference's: V − c·d = −λ log A, the WKB amplitude,
    which no mesh removes) and the mesh's (|V − V_ref|/(c·d)). Then per ``norm`` the
    adaptive solve (tol = √(2αR)·tau, at most ``budget`` unknowns) and a uniform
    mesh whose h is set so its unknowns match within 5 %. With ``target``, tol is
    re-set (up to 4 runs) until the adaptive mesh has ``target`` unknowns within 8 %,
    and the uniform mesh is matched to ``target``, so every λ and norm is compared at
    about one N. Errors: mean and max over the points of |V/c − d|/d and of
    |V − V_ref|/(c·d)."""
    world, d_at, grid, alpha, s2, phi, costs = maze_setup()
    print(f"maze, same unknowns: α={alpha:g}, σ²={s2:g}, h0={h0:g}, budget {budget}, "
          f"tol=c·{tau:g}, target N {target}; error of V/c against d on a 0.1-grid, d ≥ 0.5, "
          "≥ 0.3 from walls, c·d ≤ 0.9 φ_wall; mesh error |V − V_ref|/(c·d)", flush=True)

    def quiet(fun, *a, **k):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", fn.FemnavWarning)
            return fun(*a, **k)

    rows = []
    for lam in lams:
        c = np.sqrt(2 * alpha * lam / s2)
        problem = fn.NavigationProblem(world, sigma=s2, lam=lam, alpha=alpha, costs=costs)
        t0 = time.perf_counter()
        ref = quiet(fn.solve, problem, h=MAZE_HREF.get(lam, 0.0177))
        P, d = maze_points(ref, c, grid, d_at, phi)
        v_ref = ref.value(P)
        floor = np.abs(v_ref / c - d) / d
        fix = d <= 4.5  # the region every λ of MAZE_LAMS shares (c·d ≤ 18 at λ = 0.16)
        print(f"  λ={lam:<7g} reference N={ref.mesh.nvertices} ({time.perf_counter() - t0:.0f}s): "
              f"mean {floor.mean():.2%} max {floor.max():.2%}, on d ≤ 4.5 mean "
              f"{floor[fix].mean():.2%} ({len(d)} points, {fix.sum()} with d ≤ 4.5)", flush=True)
        rows.append((lam, "reference", ref.mesh.nvertices, floor.mean(), floor.max(),
                     floor[fix].mean(), 0.0, 0.0))

        def errs(f):
            v = f.value(P)
            tot, mesh = np.abs(v / c - d) / d, np.abs(v - v_ref) / (c * d)
            return tot.mean(), tot.max(), tot[fix].mean(), mesh.mean(), mesh.max()

        n_goal = target
        for norm in norms:
            tau_l = tau / 5 if norm == "mean" else tau  # the mean error ≈ max / 5 here
            for _ in range(4 if target else 1):  # with a target: tol until N is within 8 %
                t0 = time.perf_counter()
                fa = quiet(solve_adaptive, problem, h0, tol=c * tau_l, norm=norm,
                           max_unknowns=budget, max_steps=6)
                ta = time.perf_counter() - t0
                na = fa.mesh.nvertices
                if not target or abs(na / target - 1) <= 0.08:
                    break
                tau_l *= na / target  # N ∝ 1/tol (P1, 2D)
            n_goal = n_goal or na
            e = errs(fa)
            rows.append((lam, f"adaptive {norm}", na) + e)
            print(f"  λ={lam:<7g} adaptive {norm:<4} tol=c·{tau_l:.3g} N={na:>6} ({ta:5.1f}s, "
                  f"{len(fa.info['adapt']['history'])} meshes, {fa.info['adapt']['stopped']}) "
                  f"mean {e[0]:.2%} max {e[1]:.2%} | mesh error mean {e[3]:.3%} max {e[4]:.3%}",
                  flush=True)
        h = h0 * np.sqrt(quiet(fn.solve, problem, h=h0).mesh.nvertices / n_goal)
        for _ in range(4):  # match the unknowns (N ∝ 1/h²)
            t0 = time.perf_counter()
            fu = quiet(fn.solve, problem, h=h)
            tu = time.perf_counter() - t0
            nu = fu.mesh.nvertices
            if abs(nu / n_goal - 1) <= 0.05:
                break
            h *= np.sqrt(nu / n_goal)
        e = errs(fu)
        rows.append((lam, f"uniform h={h:.4f}", nu) + e)
        print(f"  λ={lam:<7g} uniform h={h:.4f} N={nu:>6} ({tu:5.1f}s) mean {e[0]:.2%} "
              f"max {e[1]:.2%} | mesh error mean {e[3]:.3%} max {e[4]:.3%}", flush=True)
    print("  | λ | mesh | unknowns | mean | max | mean, d ≤ 4.5 | mesh error mean | max |")
    for lam, name, n, m, x, mf, dm, dx in rows:
        print(f"  | {lam:g} | {name} | {n:,} | {m:.2%} | {x:.2%} | {mf:.2%} | {dm:.3%} | {dx:.3%} |")


def run_warm():
    """Cold against warm adaptive sequences (solve's ``initial=``): per step the unknowns,
    sweeps, iterations of the last linear solve, seconds of the solve; the final V's
    difference. Cases: the annulus of target 1 (wall 20: Ψ spans e^{−29}, scaled path)
    with the default solver and with ``solver="amg"``; a small-spread Laplace annulus
    (wall 3: the symmetric SA + CG path, warm from Ψ = e^{−W/λ}); the α = 100 maze at
    λ = 0.04 (fitted sweeps, κh ≈ 5)."""
    from femnav.geometry import MAZE_COSTS, maze_world

    small = fn.NavigationProblem(
        fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), 0.1)}), sigma=S2,
        lam=LAM, costs={"goal": 0.0, "wall": 3.0})
    maze = fn.NavigationProblem(maze_world(), sigma=2.0, lam=0.04, alpha=100.0,
                                costs=MAZE_COSTS)
    cases = [("annulus wall 20, auto", annulus(0.0), 0.2, dict(tol=0.002)),
             ("annulus wall 20, amg", annulus(0.0), 0.2, dict(tol=0.002, solver="amg")),
             ("annulus wall 3, amg (SA+CG)", small, 0.2, dict(tol=0.001, solver="amg")),
             # tol = 0.03·c, c = √(2αλ/σ²) = 2
             ("maze λ=0.04, auto", maze, 0.1, dict(tol=0.06, max_unknowns=120_000, max_steps=4))]
    print("warm start: per step N, sweeps, iterations, solve s (cold | warm)")
    rng = np.random.default_rng(1)
    for name, problem, h0, kw in cases:
        out = {}
        for warm in (False, True):
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", fn.FemnavWarning)
                f = solve_adaptive(problem, h0, warm=warm, **({"max_unknowns": 600_000} | kw))
            out[warm] = (f, time.perf_counter() - t0)
        (fc, tc), (fw, tw) = out[False], out[True]
        lo, hi = fc.mesh.p.min(axis=1), fc.mesh.p.max(axis=1)
        pts = lo + rng.uniform(size=(20_000, 2)) * (hi - lo)
        same = fw.mesh.nvertices == fc.mesh.nvertices
        if same:
            diff = f"max|V_warm − V_cold| = {np.abs(fw.V - fc.V).max():.2g}"
        else:  # compared ≥ 0.3 from the boundary (the wall layers follow each mesh)
            from scipy.spatial import cKDTree

            bn = fc.mesh.p.T[fc.mesh.boundary_nodes()]
            far = pts[cKDTree(bn).query(pts)[0] >= 0.3]
            diff = ("meshes differ (V within the fitted tolerance moved the estimate): "
                    f"max|ΔV| ≥ 0.3 from walls {np.nanmax(np.abs(fw.value(far) - fc.value(far))):.2g}")
        print(f"  {name}: total {tc:.1f} s cold, {tw:.1f} s warm; {diff} (range "
              f"{np.ptp(fc.V):.3g})", flush=True)
        for a, b in zip(fc.info["adapt"]["history"], fw.info["adapt"]["history"]):
            print(f"    N={a['unknowns']:>7} sweeps {a['sweeps']}|{b['sweeps']} iterations "
                  f"{a['iterations']}|{b['iterations']} solve {a['solve_seconds']:.2f}|"
                  f"{b['solve_seconds']:.2f} s", flush=True)


CORRIDOR_STARTS = np.array([[1.0, 1.0], [8.5, 2.0]])


def run_corridor(hs=(0.4, 0.28, 0.2, 0.14, 0.1), tols=(0.2, 0.1, 0.05), n_paths=8000,
                 dts=(0.005, 0.0025), margin=0.1, h_ref=0.05, bias=None):
    """Target 2 of issue 21: the closed-loop certificate on the corridor world.

    The demo's world (:func:`femnav.geometry.corridor_world`, narrow corridor 1.5)
    with :data:`~femnav.geometry.CORRIDOR_PARAMETERS` (Σ = 2I, λ = 1, walls 20);
    :func:`~femnav.paths.certify` from two far starts with ``n_paths`` closed-loop
    paths each, at the two time steps ``dts`` (dt and dt/2, the same for every mesh)
    and the same seed (common random numbers), with the rollouts' noise limit near
    walls (``wall_noise``, default). The rollouts are first order in dt, so
    b = excess(dt) − excess(dt/2) estimates the dt/2 run's own bias, and a mesh
    passes when excess(dt/2) ≤ 3 SE + |b| (and, the looser reading, + |V_h − V_ref|
    at the start, V_ref a uniform ``h_ref`` solve). Per mesh: unknowns, V(x0),
    the excess (closed-loop mean cost − V) ± SE at both dt, b, the verdicts.
    Uniform meshes of size ``hs``; adaptive ones from h0 = 0.4 with max-norm
    ``tols`` and ``margin`` (the estimate away from the walls: next to the corners of
    the costly walls V's error per cell does not fall with h). ``bias`` (per start):
    a dt bias measured elsewhere (``corridor_dt``, pooled) that stands in for |b|
    when ``dts`` has one step."""
    from femnav.geometry import CORRIDOR_PARAMETERS, corridor_world
    from femnav.paths import certify

    problem = fn.NavigationProblem(corridor_world(1.5), **CORRIDOR_PARAMETERS)
    print(f"corridor: certify from {CORRIDOR_STARTS.tolist()}, {n_paths} paths, dt={dts}",
          flush=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fn.FemnavWarning)
        v_ref = fn.solve(problem, h=h_ref).value(CORRIDOR_STARTS)
    rows = []

    def report(label, f, seconds):
        t0 = time.perf_counter()
        ex, se = [], []
        for dt in dts:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", fn.FemnavWarning)
                c = certify(f, CORRIDOR_STARTS, n_paths=n_paths, seed=0, dt=dt,
                            feynman_kac=False)
            ex.append(c.mean_cost - c.value)
            se.append(c.cost_stderr)
        b = ex[0] - ex[-1]  # 0 with one dt (then the bias is not measured)
        if bias is not None and len(dts) == 1:
            b = np.asarray(bias, float)
        dv = np.abs(c.value - v_ref)
        tol_a = 3 * se[-1] + np.abs(b)
        ok_a, ok_b = bool(np.all(ex[-1] <= tol_a)), bool(np.all(ex[-1] <= tol_a + dv))
        rows.append((label, f.mesh.nvertices, ok_a, ok_b, b))
        print(f"  {label:<22} N={f.mesh.nvertices:>6} solve {seconds:5.1f}s certify "
              f"{time.perf_counter() - t0:5.0f}s V={np.round(c.value, 3).tolist()} "
              f"|V−V_ref|={np.round(dv, 3).tolist()} excess dt: "
              + " ".join(f"{e:+.3f}" for e in ex[0]) + " dt/2: "
              + " ".join(f"{e:+.3f}±{s:.3f}" for e, s in zip(ex[-1], se[-1]))
              + f" b={np.round(b, 3).tolist()} 3SE+|b|={np.round(tol_a, 3).tolist()} "
              f"{'HOLDS' if ok_a else 'fails'} (with |V−V_ref|: {'HOLDS' if ok_b else 'fails'})",
              flush=True)

    for h in hs:
        t0 = time.perf_counter()
        f = fn.solve(problem, h=h)
        report(f"uniform h={h:g}", f, time.perf_counter() - t0)
    for tol in tols:
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", fn.FemnavWarning)
            f = solve_adaptive(problem, 0.4, tol=tol, margin=margin, max_unknowns=300_000)
        report(f"adaptive tol={tol:g}", f, time.perf_counter() - t0)
        print("     steps (N, est):", [(s["unknowns"], round(s["estimate"], 4)) for s in
                                       f.info["adapt"]["history"]], f.info["adapt"]["stopped"],
              flush=True)
    print("  | mesh | unknowns | 3 SE + |b| | + |V − V_ref| |")
    for label, n, a, b, _ in rows:
        print(f"  | {label} | {n:,} | {'holds' if a else 'fails'} | {'holds' if b else 'fails'} |")
    if len(dts) > 1:  # per mesh b is mostly noise: pooled over the meshes
        bs = np.array([r[-1] for r in rows])
        print(f"  pooled b = excess(dt) − excess(dt/2) per start: {np.round(bs.mean(0), 3).tolist()}"
              f" ± {np.round(bs.std(0, ddof=1) / np.sqrt(len(bs)), 3).tolist()} (SD per mesh "
              f"{np.round(bs.std(0, ddof=1), 3).tolist()})", flush=True)


def run_effectivity():
    """Estimate / true max error of V on the exact solutions (uniform meshes)."""
    import femnav.geometry as g3

    rng = np.random.default_rng(0)
    print("effectivity (max norm; true error at random points, off the chord band h/4 "
          "at the outer wall):")

    def table(name, solve_at, hs, exact, sample):
        cells = []
        for h in hs:
            f = solve_at(h)
            x, r = sample(h)
            v = f.value(x)
            ok = np.isfinite(v)
            err = np.max(np.abs(v[ok] - exact(r[ok])))
            est = f.error_estimate()["estimate"]
            cells.append(f"h={h:g}: {est:.3g}/{err:.3g} = {est / err:.2f}")
        print(f"  {name:<34}" + " | ".join(cells), flush=True)

    def ring(a, b, d=2):
        def sample(h, n=100_000):
            r = np.r_[np.sqrt(rng.uniform(a**2, (b - h / 4) ** 2, n)),
                      rng.uniform(b - h / 4 - 0.01, b - h / 4, n // 4),
                      rng.uniform(a, a + 0.01, n // 4)]
            u = rng.normal(size=(r.size, d))
            return u / np.linalg.norm(u, axis=1, keepdims=True) * r[:, None], r
        return sample

    a, b, lam, s2, phi = 0.5, 3.0, 0.7, 1.5, 5.0
    world = fn.World(fn.disc((0, 0), b), goals={"goal": fn.disc((0, 0), a)})
    for alpha in (0.0, 2.0, 50.0):
        k = np.sqrt(2 * alpha / (lam * s2))
        pr = fn.NavigationProblem(world, sigma=s2, lam=lam, alpha=alpha,
                                  costs={"goal": 0.0, "wall": phi})
        table(f"annulus α={alpha:g}", lambda h, pr=pr: fn.solve(pr, h=h), (0.16, 0.08, 0.04),
              lambda r, k=k: -lam * annulus_log_psi(r, a, b, 0.0, phi, lam, k), ring(a, b))
    D = np.diag([1.6, 0.7])
    ew = fn.World(fn.ellipse((0, 0), (b * 1.6, b * 0.7)),
                  goals={"goal": fn.ellipse((0, 0), (a * 1.6, a * 0.7))})
    pe = fn.NavigationProblem(ew, sigma=s2 * D @ D, lam=lam, costs={"goal": 0.0, "wall": phi})

    def ell_sample(h):
        x, r = ring(a, b)(h / 1.6)
        return x @ D, r
    table("elliptic annulus (Σ = 1.5 D²)", lambda h: fn.solve(pe, h=h), (0.16, 0.08, 0.04),
          lambda r: -lam * annulus_log_psi(r, a, b, 0.0, phi, lam, 0.0), ell_sample)
    # dynamic range: κ(b − a) = 2000, wall cost 2000 λ (tests/test_numerics.py)
    ai, bo = 0.5, 1.5
    kd = 2000.0 / (bo - ai)
    dw = fn.World(fn.disc((0, 0), bo), goals={"goal": fn.disc((0, 0), ai)})
    pd = fn.NavigationProblem(dw, sigma=1.0, lam=1.0, alpha=0.5 * kd**2,
                              costs={"goal": 0.0, "wall": 2000.0})
    table("dynamic-range annulus", lambda h: fn.solve(pd, h=h), (0.08, 0.04),
          lambda r: -annulus_log_psi(r, ai, bo, 0.0, 2000.0, 1.0, kd), ring(ai, bo))
    # shell (3D P1), Laplace, Ψ(a) = 1, Ψ(b) = e^{-1}
    sh = g3.World3D(g3.ball((0, 0, 0), 1.0), goals={"goal": g3.ball((0, 0, 0), 0.5)})
    ps = fn.NavigationProblem(sh, sigma=1.0, lam=1.0, costs={"goal": 0.0, "wall": 1.0})
    gb = np.exp(-1.0)
    c1 = (1 - gb) / (1 / 0.5 - 1)

    def shell_exact(r):
        return -np.log(1 - c1 / 0.5 + c1 / r)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fn.FemnavWarning)
        table("shell (3D)", lambda h: fn.solve(ps, h=h), (0.2, 0.14, 0.1), shell_exact,
              ring(0.5, 1.0, 3))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="+", default=["effectivity", "annulus", "annulus2", "maze"])
    ap.add_argument("--lams", nargs="+", type=float, default=list(MAZE_LAMS))
    ap.add_argument("--tau", type=float, default=0.03, help="maze_same: tol = c·tau")
    ap.add_argument("--budget", type=int, default=80_000, help="maze_same: max_unknowns")
    ap.add_argument("--target", type=int, default=None, help="maze_same: unknowns to aim at")
    ap.add_argument("--norms", nargs="+", default=["max", "mean"], help="maze_same: norms")
    args = ap.parse_args()
    print("uptime:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    if "annulus" in args.cases:
        run_annulus(0.0, (0.05, 0.025, 0.0125), (0.01, 0.004, 0.002, 0.001))
    if "annulus2" in args.cases:
        run_annulus(2.0, (0.05, 0.025, 0.0125), (0.01, 0.004, 0.002))
    if "effectivity" in args.cases:
        run_effectivity()
    if "maze" in args.cases:
        run_maze(lams=args.lams)
    if "corridor_dt" in args.cases:  # the rollouts' dt bias: dt against dt/2, pooled
        run_corridor(hs=(0.4, 0.28, 0.24, 0.2, 0.14, 0.1), tols=(0.4, 0.3))
    if "corridor" in args.cases:  # the verdicts: 24k paths at dt/2 (3 SE ≈ 0.09)
        # bias: corridor_dt's pooled b + its SE, measured 0.030 ± 0.027 and 0.026 ± 0.029
        run_corridor(hs=(0.28, 0.24, 0.2, 0.14, 0.1), tols=(0.4, 0.3), n_paths=24000,
                     dts=(0.0025,), bias=(0.057, 0.055))
    if "warm" in args.cases:
        run_warm()
    if "maze_same" in args.cases:
        run_maze_same(lams=args.lams, budget=args.budget, tau=args.tau, target=args.target,
                      norms=args.norms)
    print("uptime:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())


if __name__ == "__main__":
    main()
