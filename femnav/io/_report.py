"""``femnav compare`` as a function: a scene in, a Markdown table and a figure out."""

from __future__ import annotations

from ..baselines import METHODS, compare
from ._files import atomic_path
from ._scene import load_scene

__all__ = ["run_compare_cli"]


def run_compare_cli(scene_path, out_md, out_png=None, n_paths=200, seed=0, *,
                    methods=METHODS, h=None, **compare_kwargs):
    """``femnav compare SCENE.toml``: compare methods on a scene, write table and figure.

    Parameters
    ----------
    scene_path : path
        A scene file (see :func:`femnav.load_scene`); its mesh h and order are used.
    out_md : path
        The Markdown table (written atomically).
    out_png : path, optional
        The side-by-side figure (written atomically).
    n_paths, seed : int
    methods : sequence of str
    h : float, optional
        Overrides the scene's mesh size.
    **compare_kwargs
        Passed on to :func:`compare` (``x0``, ``n_starts``, ``kappa``, ...).

    Returns
    -------
    CompareResult
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scene = load_scene(scene_path)
    res = compare(scene.problem, methods, n_paths=n_paths, seed=seed,
                  h=h if h is not None else scene.h, order=scene.order, **compare_kwargs)
    text = f"# femnav compare {scene_path}\n\n" + res.table
    with atomic_path(out_md) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
    if out_png is not None:
        fig = res.figure(out_png)
        plt.close(fig)
    print(text)
    return res
