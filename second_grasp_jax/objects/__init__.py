"""Stage 1: the object library (procedural part-labelled objects, user meshes).

  make_dataset(out_dir, n_per_category, seed)  -> manifest path
  import_meshes(src_dir, out_dir, scale=None, seed=0) -> manifest path
  load_manifest(dir) -> Manifest (.objects: list[ObjectRecord])

See README.md in this folder for the files and array shapes.
"""

from second_grasp_jax.objects.categories import (CATEGORIES, PART_NAMES, SEEN_CATEGORIES,
                                                 UNSEEN_CATEGORIES)
from second_grasp_jax.objects.dataset import (SPLITS, Manifest, ObjectRecord, default_config,
                                              import_meshes, load_manifest, make_dataset)
from second_grasp_jax.objects.meshio import MeshError

__all__ = ["CATEGORIES", "PART_NAMES", "SEEN_CATEGORIES", "UNSEEN_CATEGORIES", "SPLITS",
           "Manifest", "ObjectRecord", "default_config", "import_meshes", "load_manifest", "make_dataset", "MeshError"]
