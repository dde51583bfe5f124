"""``femnav solve map.yaml``: a ROS map, a goal or a named place, the field, its figure."""

from __future__ import annotations

import time
from pathlib import Path

__all__ = ["cmd_solve_map", "is_map_file", "MAP_ONLY_OPTIONS", "MAP_DEFAULTS"]

#: the problem a map is solved for unless the command line says otherwise: the
#: minimum-time regime (κ = √(2α/(λσ²)) ≈ 21 per metre, V ≈ 1.05 · distance)
MAP_DEFAULTS = {"lam": 0.05, "sigma": 0.3, "alpha": 1.0, "cost": 50.0}
MAP_ONLY_OPTIONS = ("goal", "place", "places", "inflate", "unknown", "lam", "sigma", "alpha",
                    "cost")


def is_map_file(path) -> bool:
    return Path(path).suffix.lower() in (".yaml", ".yml")


def _parse_goal(text, resolution):
    from ..errors import InputError

    try:
        v = [float(t) for t in text.split(",")]
    except ValueError:
        v = []
    if len(v) not in (2, 3) or not all(abs(t) < float("inf") for t in v) or (
            len(v) == 3 and not v[2] > 0):
        raise InputError(f"--goal {text!r}: expected X,Y or X,Y,R (R > 0, metres)")
    if len(v) == 2:
        v.append(max(2 * resolution, 0.1))
    return tuple(v)


def _parse_unknown(text):
    if text in ("obstacle", "free"):
        return text
    from ..errors import InputError

    try:
        return float(text)
    except ValueError:
        raise InputError(f"--unknown {text!r}: expected obstacle, free or a cost "
                         "(a number)") from None


def _places_file(args):
    if args.places is not None:
        return Path(args.places)
    for name in (Path(args.scene).stem + ".places.yaml", "places.yaml", "places.toml"):
        p = Path(args.scene).parent / name
        if p.is_file():
            return p
    return None


def cmd_solve_map(args, check_outputs, sample_starts, report) -> int:
    """Solve the navigation problem of a ROS map for a goal or a place (see ``femnav solve -h``)."""
    from ..errors import InputError
    from ..facade import solve
    from ..io import load_map, plot_map_field, read_map, read_places, save_figure
    from ..problem import NavigationProblem

    check_outputs(args.output, args.plot)
    data, frame, _ = read_map(args.scene)
    places_path = _places_file(args)
    places = read_places(places_path) if places_path is not None else {}
    if args.goal is not None and args.place is not None:
        raise InputError("give --goal X,Y[,R] or --place NAME, not both")
    if args.goal is not None:
        goals = {"goal": _parse_goal(args.goal, frame.resolution)}
    elif args.place is not None:
        if args.place not in places:
            where = f"in {str(places_path)!r}" if places_path else "(no places file: --places)"
            raise InputError(f"--place {args.place!r} is not a place {where}; known: "
                             f"{sorted(places) or 'none'}")
        goals = {args.place: places[args.place]}
    else:
        raise InputError("femnav solve MAP.yaml needs --goal X,Y[,R] or --place NAME")
    t = time.perf_counter()
    world = load_map(args.scene, goals=goals, inflate=args.inflate or 0.0,
                     unknown=_parse_unknown(args.unknown or "obstacle"))
    stages = {"world": time.perf_counter() - t}
    get = {k: (getattr(args, k) if getattr(args, k) is not None else v)
           for k, v in MAP_DEFAULTS.items()}
    problem = NavigationProblem(world, sigma=get["sigma"], lam=get["lam"], alpha=get["alpha"],
                                costs={"obstacle": get["cost"], "wall": get["cost"],
                                       "goal": 0.0})
    h = args.h if args.h is not None else frame.resolution
    print(f"femnav solve {args.scene}: map {frame.shape[0]} x {frame.shape[1]} cells at "
          f"{frame.resolution:g} m, goal {list(goals)[0]!r}, {len(world.obstacles)} obstacle "
          f"part(s), h = {h:g}")
    field = solve(problem, h=h, order=args.order or 1)
    stages.update(field.info["seconds"])
    wrote = []
    if args.output is not None:
        t0 = time.perf_counter()
        field.save(args.output)
        stages["write"] = time.perf_counter() - t0
        wrote.append(str(args.output))
    if args.plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        t0 = time.perf_counter()
        others = [p[:2] for n, p in places.items() if n not in goals]
        starts = others if others else sample_starts(field, 5)
        w, hgt = frame.shape[1], frame.shape[0]
        fig, ax = plt.subplots(figsize=(7.0, max(3.0, 7.0 * hgt / max(w, 1)) + 0.6))
        plot_map_field(field, data, frame, ax, starts=starts)
        for name, p in places.items():
            ax.annotate(name, p[:2], color="w", fontsize=7, xytext=(3, 3),
                        textcoords="offset points")
        ax.set_title(f"V to {list(goals)[0]!r} on {Path(args.scene).name}")
        save_figure(fig, args.plot, dpi=130, bbox_inches="tight")
        plt.close(fig)
        stages["plot"] = time.perf_counter() - t0
        wrote.append(str(args.plot))
    stages["total"] = time.perf_counter() - t
    report(field, stages)
    print("  wrote     " + (", ".join(wrote) if wrote else "nothing (give -o and/or --plot)"))
    return 0
