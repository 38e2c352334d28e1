"""Stage 3: semantic contact maps (renders, proposals, masks, SGCR, quality).

Public SGCR functions (pure JAX, jit- and vmap-able), importable from here:

  run_sgcr(inputs: SgcrInputs, key, params: SgcrParams) -> SgcrOutputs
                                                 # = contact.sgcr.sgcr (the module
                                                 # `sgcr` keeps its name here)
  sgcr_batch(inputs, keys, params)               # vmapped over a leading axis
  default_config(), params_from_config(cfg)      # SGCR's ConfigDict -> static params
  calibrate_confidence, initial_scores, cross_view_support, refine_semantic,
  normalize_scores, normals_from_depth, pixel_normals, subsample,
  farthest_point_sampling, select_seeds, largest_component, convex_pair_keep
  build_volume(mesh, resolution, margin_voxels) -> Volume; sdf_lookup(volume, pts)
  build_contact_maps(objects_dir, renders_dir, out_dir, cfg) -> Path

Exports resolve lazily, so `import second_grasp_jax.contact.cli` (the CLI) does
not import JAX.
"""

import importlib

_EXPORTS = {
    "run_sgcr": ("sgcr", "sgcr"),
    "sgcr_batch": ("sgcr", "sgcr_batch"),
    "SgcrInputs": ("sgcr", "SgcrInputs"),
    "SgcrOutputs": ("sgcr", "SgcrOutputs"),
    "SgcrParams": ("sgcr", "SgcrParams"),
    "default_config": ("sgcr", "default_config"),
    "params_from_config": ("sgcr", "params_from_config"),
    "neighbour_matrix": ("sgcr", "neighbour_matrix"),
    "calibrate_confidence": ("sgcr", "calibrate_confidence"),
    "initial_scores": ("sgcr", "initial_scores"),
    "cross_view_support": ("sgcr", "cross_view_support"),
    "refine_semantic": ("sgcr", "refine_semantic"),
    "normalize_scores": ("sgcr", "normalize_scores"),
    "normals_from_depth": ("sgcr", "normals_from_depth"),
    "pixel_normals": ("sgcr", "pixel_normals"),
    "subsample": ("sgcr", "subsample"),
    "farthest_point_sampling": ("sgcr", "farthest_point_sampling"),
    "select_seeds": ("sgcr", "select_seeds"),
    "largest_component": ("sgcr", "largest_component"),
    "convex_pair_keep": ("sgcr", "convex_pair_keep"),
    "Volume": ("volume", "Volume"),
    "build_volume": ("volume", "build_volume"),
    "sdf_lookup": ("volume", "sdf_lookup"),
    "build_contact_maps": ("maps", "build_contact_maps"),
    "load_contact_maps": ("maps", "load_contact_maps"),
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
  if name in _EXPORTS:
    module, attr = _EXPORTS[name]
    return getattr(importlib.import_module(f"{__name__}.{module}"), attr)
  raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
