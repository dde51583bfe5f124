"""Files, scenes and figures: VTK/npz output, TOML scenes, plots.

Modules here are private; this package's public names are the ones below."""

from ._files import (FIELD_FORMATS, FIGURE_FORMATS, atomic_path, check_output_path,
                     field_to_meshio, figure_dir, remove_live_temporaries)
from ._scene import Scene, load_scene, parse_scene, shape_from_spec
from ._report import run_compare_cli
from ._export import (COSTMAP_MODES, FREE_LEVELS, LETHAL, UNKNOWN, costmap_frame, decode_costmap, grid_of,
                      read_costmap_scale, value_costmap, write_costmap, write_grid)
from ._mapplot import map_corners, plot_map, plot_map_field
from ._map import (MAP_MODES, MAX_MAP_CELLS, MapFile, load_map, read_map, read_map_image,
                   read_map_yaml, read_places)
from ._mapwrite import write_map
from ._store import FORMAT, StoredProblem, StoredWorld, load_field, save_field, save_npz
from ._plots import (
    plot_field,
    plot_world,
    plot_paths,
    plot_rollouts,
    representative_paths,
    plot_quiver,
    plot_streamlines,
    plot_slices,
    save_figure,
)

__all__ = [
    "MAP_MODES",
    "map_corners",
    "plot_map",
    "plot_map_field",
    "MAX_MAP_CELLS",
    "MapFile",
    "load_map",
    "read_map",
    "read_map_image",
    "read_map_yaml",
    "read_places",
    "write_map",
    "grid_of",
    "write_grid",
    "write_costmap",
    "LETHAL",
    "UNKNOWN",
    "FREE_LEVELS",
    "COSTMAP_MODES",
    "value_costmap",
    "costmap_frame",
    "decode_costmap",
    "read_costmap_scale",
    "load_field",
    "save_npz",
    "StoredProblem",
    "StoredWorld",
    "FORMAT",
    "figure_dir",
    "FIELD_FORMATS",
    "FIGURE_FORMATS",
    "check_output_path",
    "remove_live_temporaries",
    "run_compare_cli",
    "atomic_path",
    "save_field",
    "field_to_meshio",
    "Scene",
    "load_scene",
    "parse_scene",
    "shape_from_spec",
    "plot_field",
    "plot_world",
    "plot_paths",
    "plot_rollouts",
    "representative_paths",
    "plot_quiver",
    "plot_streamlines",
    "plot_slices",
    "save_figure",
]
