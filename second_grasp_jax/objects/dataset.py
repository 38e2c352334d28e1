"""Object datasets on disk: procedural objects, imported meshes, the manifest.

Layout (see docs/architecture.md, stage 1):

  <out>/manifest.json
  <out>/<object_id>/mesh.ply        watertight mesh, object frame, metres
  <out>/<object_id>/face_part.npy   (F,) int32 index into part_names (-1: none)
  <out>/<object_id>/collision.npz   convex pieces, box proxies, mass (collision.py)
  <out>/<object_id>/record.json     the object's manifest entry (written last)
  <out>/.cache/coacd/               CoACD results by mesh hash

Every file is written atomically and `record.json` last, so an object with a
record whose fingerprint and file hashes match is complete: a re-run skips it.
Files are byte-deterministic for a seed (npz members carry a fixed timestamp).
"""

from __future__ import annotations

import dataclasses
import io as _io
import pathlib
import zipfile
from typing import Any, Sequence

import numpy as np
import trimesh

from second_grasp_jax import io
from second_grasp_jax.config import ConfigDict, apply_overrides, locked
from second_grasp_jax.objects import categories as cats
from second_grasp_jax.objects import collision as coll
from second_grasp_jax.objects.shapes import ShapeError
from second_grasp_jax.progress import progress, warn

FORMAT = "second-grasp-objects/1"
SPLITS = ("train", "test_seen", "test_unseen")
# Bump when generated geometry changes, so stale objects are rebuilt on resume.
GENERATOR_VERSION = 3
PAPER_SCALES = (0.06, 0.08, 0.10, 0.12, 0.15)
GENERATE_ATTEMPTS = 3


def default_config() -> ConfigDict:
  """The objects stage config (override with dotted keys)."""
  return locked(dict(
      test_fraction=0.2,  # share of each seen category's instances held out
      collision=dict(
          method="coacd",  # "coacd" | "parts" (hull per labelled part) | "hull"
          max_pieces=8,
          max_piece_verts=64,  # MJX-friendly convex hulls
          # Cheap CoACD settings: ~1 s per object on one CPU core.
          threshold=0.08, preprocess_mode="off", preprocess_resolution=30,
          resolution=1000, mcts_nodes=10, mcts_iterations=40, mcts_max_depth=2,
          seed=0,
          min_box_half=0.0005,  # m: flat pieces get at least this box half-size
          # Split a piece's box when one plane cut saves at least this share of
          # the object's total box volume (collision.split_loose_pieces); 0: off.
          # Off keeps the datasets made before it byte for byte.
          split_min_gain=0.0,
          # 2 to max_pieces - 1: a loop handle (a mug's, a kettle's) is cut
          # into this many pieces along its curve (collision.loop_handle_arcs),
          # so its boxes leave the loop open to a finger; 0: off (datasets made
          # before it stay valid byte for byte).
          handle_arcs=0,
          cache_dir="",  # CoACD cache; "" = <out>/.cache/coacd (share one across runs)
      ),
      mass=dict(density=500.0, min_mass=0.02, max_mass=1.5),  # kg/m^3, kg
      imports=dict(
          # Which extent `scale` sets: "half_diagonal" (half the bounding-box
          # diagonal ~ the bounding-sphere radius: DexGraspNet's convention, whose
          # meshes fit a unit sphere and are multiplied by the scale),
          # "diagonal", "max_extent", or "native" (the file's own size, only
          # centred; the record's scale is then its half diagonal).
          scale_extent="half_diagonal",
          scales=list(PAPER_SCALES),
          max_faces=20000,  # decimate above this
          mm_extent=10.0,  # an extent above this (file units) is taken as millimetres
          require_watertight=False,  # False: keep open meshes (mass from the hull)
          # DexGraspNet's decomposed.obj already holds CoACD pieces: use them as
          # the collision pieces (merged down to max_pieces) instead of re-running.
          use_source_pieces=True,
      ),
  ))


def _cfg(overrides) -> ConfigDict:
  """The objects config with `overrides`; raises ValueError naming a bad key."""
  cfg = apply_overrides(default_config(), overrides)
  # checked once here: per object it would drop every object with a handle
  coll.check_handle_arcs(cfg.collision.handle_arcs, cfg.collision.max_pieces)
  return cfg


def _collision_key(cfg: ConfigDict) -> dict:
  """The collision settings that change the output (not where the cache lives;
  the box split and the handle arcs only when on, so records made before them
  stay valid)."""
  return {k: v for k, v in cfg.collision.to_dict().items()
          if k != "cache_dir" and not (k in ("split_min_gain", "handle_arcs") and not v)}


# --------------------------------------------------------------------------- files


def write_npz_stable(path: pathlib.Path, **arrays: np.ndarray) -> None:
  """Compressed npz with fixed member timestamps: same arrays, same bytes."""
  buf = _io.BytesIO()
  with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
    for key in sorted(arrays):
      info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
      info.compress_type = zipfile.ZIP_DEFLATED
      member = _io.BytesIO()
      np.lib.format.write_array(member, np.asarray(arrays[key]), allow_pickle=False)
      zf.writestr(info, member.getvalue())
  io.write_bytes(path, buf.getvalue())


def _write_npy(path: pathlib.Path, array: np.ndarray) -> None:
  buf = _io.BytesIO()
  np.save(buf, array, allow_pickle=False)
  io.write_bytes(path, buf.getvalue())


def _write_ply(path: pathlib.Path, mesh: trimesh.Trimesh) -> None:
  io.write_bytes(path, trimesh.exchange.ply.export_ply(mesh, encoding="binary"))


# ------------------------------------------------------------------------- records


@dataclasses.dataclass
class ObjectRecord:
  """One object of a dataset (a manifest entry); paths are relative to `root`."""
  id: str
  category: str
  split: str
  scale: float
  scale_extent: str
  part_names: list[str]
  mesh_path: str
  face_part_path: str
  collision_path: str
  source: str
  hashes: dict[str, str]
  mass: float
  n_faces: int
  n_vertices: int
  collision_method: str
  watertight: bool = True
  seed: int | None = None
  params: dict[str, Any] = dataclasses.field(default_factory=dict)
  warnings: list[str] = dataclasses.field(default_factory=list)
  fingerprint: str = ""
  root: pathlib.Path = dataclasses.field(default=pathlib.Path("."), repr=False, compare=False)

  def to_json(self) -> dict[str, Any]:
    d = dataclasses.asdict(self)
    d.pop("root")
    return d

  @classmethod
  def from_json(cls, d: dict[str, Any], root: pathlib.Path) -> "ObjectRecord":
    fields = {f.name for f in dataclasses.fields(cls)} - {"root"}
    return cls(**{k: v for k, v in d.items() if k in fields}, root=pathlib.Path(root))

  def path(self, which: str) -> pathlib.Path:
    return self.root / getattr(self, f"{which}_path")

  def load_mesh(self) -> trimesh.Trimesh:
    """The mesh in the object frame (centred, z up, metres), faces in file order."""
    return trimesh.load(self.path("mesh"), process=False, force="mesh")

  def face_part(self) -> np.ndarray:
    """`(F,)` int32 part index per face into `part_names`; -1 for unlabelled meshes."""
    return np.load(self.path("face_part")).astype(np.int32)

  def collision(self) -> dict[str, np.ndarray]:
    """The `collision.npz` arrays (see `second_grasp_jax.objects.collision`)."""
    return io.read_npz(self.path("collision"))

  def files_ok(self) -> bool:
    """Whether every file exists and matches its recorded sha256."""
    for which in ("mesh", "face_part", "collision"):
      p = self.path(which)
      if not p.exists() or io.file_sha256(p) != self.hashes.get(which):
        return False
    return True


@dataclasses.dataclass
class Manifest:
  root: pathlib.Path
  objects: list[ObjectRecord]
  skipped: list[dict[str, str]]
  info: dict[str, Any]

  def split(self, name: str) -> list[ObjectRecord]:
    if name not in SPLITS:
      raise ValueError(f"unknown split {name!r}; known: {SPLITS}")
    return [o for o in self.objects if o.split == name]

  def by_id(self, object_id: str) -> ObjectRecord:
    for o in self.objects:
      if o.id == object_id:
        return o
    raise KeyError(f"no object {object_id!r} in {self.root}")


def load_manifest(path: str | pathlib.Path) -> Manifest:
  """Loads `<dir>/manifest.json` (a directory or the manifest file itself)."""
  path = pathlib.Path(path)
  if path.is_dir():
    path = path / "manifest.json"
  if not path.exists():
    raise ValueError(f"no objects manifest at {path}")
  data = io.read_json(path)
  if data.get("format") != FORMAT:
    raise ValueError(f"{path}: not an objects manifest (format {data.get('format')!r})")
  root = path.parent
  objects = [ObjectRecord.from_json(d, root) for d in data["objects"]]
  info = {k: v for k, v in data.items() if k not in ("objects", "skipped")}
  return Manifest(root, objects, list(data.get("skipped", [])), info)


def _existing_record(obj_dir: pathlib.Path, fingerprint: str) -> ObjectRecord | None:
  rec_path = obj_dir / "record.json"
  if not rec_path.exists():
    return None
  try:
    rec = ObjectRecord.from_json(io.read_json(rec_path), obj_dir.parent)
  except (ValueError, TypeError, KeyError):
    return None
  return rec if rec.fingerprint == fingerprint and rec.files_ok() else None


def _write_object(out: pathlib.Path, object_id: str, mesh: trimesh.Trimesh,
                  face_part: np.ndarray, cfg: ConfigDict, pieces=None,
                  **fields) -> ObjectRecord:
  """Writes mesh, labels and collision of one object, then its record.json."""
  obj_dir = out / object_id
  obj_dir.mkdir(parents=True, exist_ok=True)
  cache_dir = pathlib.Path(cfg.collision.cache_dir or out / ".cache" / "coacd")
  part_names = list(fields.get("part_names", []))
  arrays, method = coll.build_collision(
      mesh, face_part, cfg.collision, cfg.mass, cache_dir=cache_dir, name=object_id,
      pieces=pieces,
      handle_part=part_names.index("handle") if "handle" in part_names else None)
  _write_ply(obj_dir / "mesh.ply", mesh)
  _write_npy(obj_dir / "face_part.npy", np.asarray(face_part, np.int32))
  write_npz_stable(obj_dir / "collision.npz", **arrays)
  rec = ObjectRecord(
      id=object_id, mesh_path=f"{object_id}/mesh.ply",
      face_part_path=f"{object_id}/face_part.npy",
      collision_path=f"{object_id}/collision.npz",
      hashes={w: io.file_sha256(obj_dir / f) for w, f in
              (("mesh", "mesh.ply"), ("face_part", "face_part.npy"),
               ("collision", "collision.npz"))},
      mass=round(float(arrays["mass"]), 6), n_faces=int(len(mesh.faces)),
      n_vertices=int(len(mesh.vertices)), collision_method=method,
      watertight=bool(mesh.is_watertight), root=out, **fields)
  io.write_json(obj_dir / "record.json", rec.to_json())
  return rec


def _write_manifest(out: pathlib.Path, records: Sequence[ObjectRecord],
                    skipped: Sequence[dict[str, str]], **info) -> pathlib.Path:
  path = out / "manifest.json"
  counts = {s: sum(r.split == s for r in records) for s in SPLITS}
  io.write_json(path, dict(format=FORMAT, **info, counts=counts,
                           objects=[r.to_json() for r in records], skipped=list(skipped)))
  return path


def _report_skipped(skipped: Sequence[dict[str, str]]) -> None:
  if skipped:
    warn(f"skipped {len(skipped)} object(s):")
    for s in skipped:
      warn(f"  {s['source']}: {s['reason']}")


# ------------------------------------------------------------------- procedural


def instance_seed(seed: int, category: str, instance: int) -> int:
  """A stable 32-bit seed per (dataset seed, category, instance)."""
  entropy = [int(seed), *category.encode(), int(instance)]
  return int(np.random.SeedSequence(entropy).generate_state(1)[0])


def _scale_of(mesh: trimesh.Trimesh) -> float:
  return float(np.linalg.norm(mesh.extents) / 2)


def _make_one(out: pathlib.Path, object_id: str, category: str, obj_seed: int, split: str,
              fingerprint: str, cfg: ConfigDict) -> ObjectRecord:
  for attempt in range(GENERATE_ATTEMPTS):
    # A rare draw can give a non-manifold union: redraw deterministically.
    seed_used = obj_seed if attempt == 0 else instance_seed(obj_seed, category, attempt)
    try:
      lm, params = cats.generate(category, seed_used)
      if not lm.to_trimesh().is_watertight:  # the contract: every mesh is closed
        raise ShapeError("union is not watertight")
      break
    except ShapeError as e:
      if attempt == GENERATE_ATTEMPTS - 1:
        raise
      warn(f"{object_id}: seed {seed_used}: {e}; redrawing")
  obj_seed = seed_used
  mesh = lm.to_trimesh()
  return _write_object(
      out, object_id, mesh, lm.face_part, cfg, category=category, split=split,
      scale=round(_scale_of(mesh), 6), scale_extent="half_diagonal",
      part_names=list(lm.part_names), source=f"procedural:{category}", seed=obj_seed,
      params=params, fingerprint=fingerprint)


def _make_one_worker(args) -> tuple[str, Any]:
  """Process-pool entry: ("ok", record json) or ("error", reason)."""
  out, object_id, category, obj_seed, split, fingerprint, cfg_dict = args
  try:
    rec = _make_one(pathlib.Path(out), object_id, category, obj_seed, split, fingerprint,
                    locked(cfg_dict))
    return "ok", rec.to_json()
  except Exception as e:  # reported by the parent, which skips the object
    return "error", f"{type(e).__name__}: {e}"


def make_dataset(out_dir: str | pathlib.Path, n_per_category: int, seed: int = 0,
                 categories: Sequence[str] | None = None,
                 config_overrides=None, workers: int = 1) -> pathlib.Path:
  """Makes `n_per_category` procedural objects of each category.

  Seen categories are split into "train" and "test_seen" instances
  (config `test_fraction`), unseen categories are "test_unseen". Same seed, same
  bytes (whatever `workers`); objects already on disk with matching hashes are
  kept (resume).

  Args:
    out_dir: the dataset directory.
    n_per_category: instances per category (>= 1).
    seed: the dataset seed.
    categories: a subset of `categories.CATEGORIES` (default: all).
    config_overrides: dotted-key overrides of `default_config()`.
    workers: processes building objects in parallel (CoACD dominates: use the
      machine's cores for large datasets).

  Returns:
    The manifest path.

  Raises:
    ValueError: for an unknown category, n_per_category < 1 or workers < 1.
  """
  cfg = _cfg(config_overrides)
  if n_per_category < 1:
    raise ValueError(f"n_per_category must be >= 1, got {n_per_category}")
  if workers < 1:
    raise ValueError(f"workers must be >= 1, got {workers}")
  categories = list(cats.CATEGORIES if categories is None else categories)
  unknown = [c for c in categories if c not in cats.CATEGORIES]
  if unknown:
    raise ValueError(f"unknown categories {unknown}; known: {list(cats.CATEGORIES)}")
  out = pathlib.Path(out_dir)
  out.mkdir(parents=True, exist_ok=True)
  results: dict[str, ObjectRecord | str] = {}
  todo = []
  for category in categories:
    for i in range(n_per_category):
      object_id = f"{category}_{i:04d}"
      obj_seed = instance_seed(seed, category, i)
      split = cats.split_of(category, i, n_per_category, cfg.test_fraction)
      fingerprint = io.tree_fingerprint(GENERATOR_VERSION, category, obj_seed, split,
                                        _collision_key(cfg), cfg.mass.to_dict())
      rec = _existing_record(out / object_id, fingerprint)
      results[object_id] = rec
      if rec is None:
        todo.append((str(out), object_id, category, obj_seed, split, fingerprint,
                     cfg.to_dict()))
  for job, (status, value) in zip(todo, _run_jobs(_make_one_worker, todo, workers,
                                                  desc="objects", unit="obj")):
    results[job[1]] = ObjectRecord.from_json(value, out) if status == "ok" else value
  records, skipped = [], []
  for object_id, rec in results.items():
    if isinstance(rec, ObjectRecord):
      records.append(rec)
    else:  # one bad object never kills the batch
      warn(f"{object_id}: {rec}")
      skipped.append(dict(source=object_id, reason=rec))
  _report_skipped(skipped)
  return _write_manifest(
      out, records, skipped, kind="procedural", seed=seed, n_per_category=n_per_category,
      categories={c: list(cats.PART_NAMES[c]) for c in categories},
      seen_categories=[c for c in categories if c in cats.SEEN_CATEGORIES],
      unseen_categories=[c for c in categories if c in cats.UNSEEN_CATEGORIES],
      generator_version=GENERATOR_VERSION, config=cfg.to_dict())


# ------------------------------------------------------------------------ import


def _choose_scale(seed: int, object_id: str, scales: Sequence[float]) -> float:
  rng = np.random.default_rng(np.random.SeedSequence([int(seed), *object_id.encode()]))
  return float(scales[int(rng.integers(len(scales)))])


def _import_one_worker(args) -> tuple[str, Any]:
  """One user mesh -> ("ok", record json) or ("error", reason); resumes."""
  from second_grasp_jax.objects import meshio
  out, object_id, path, rel, category, obj_scale, split, cfg_dict = args
  out, path, cfg = pathlib.Path(out), pathlib.Path(path), locked(cfg_dict)
  try:
    src_hash = io.file_sha256(path)
    fingerprint = io.tree_fingerprint(GENERATOR_VERSION, src_hash, float(obj_scale), split,
                                      cfg.imports.to_dict(), _collision_key(cfg),
                                      cfg.mass.to_dict())
    rec = _existing_record(out / object_id, fingerprint)
    if rec is None:
      mesh, notes = meshio.load_user_mesh(path, cfg.imports, float(obj_scale))
      for note in notes:
        warn(f"{rel}: {note}")
      pieces = None
      if cfg.imports.use_source_pieces and path.name == "decomposed.obj":
        pieces = meshio.source_pieces(path, mesh) or None
      rec = _write_object(
          out, object_id, mesh, np.full(len(mesh.faces), -1, np.int32), cfg, pieces=pieces,
          category=category, split=split,
          scale=(_scale_of(mesh) if cfg.imports.scale_extent == "native"
                 else float(obj_scale)),
          scale_extent=cfg.imports.scale_extent, part_names=[], source=rel,
          params=dict(source_sha256=src_hash), warnings=notes, fingerprint=fingerprint)
    return "ok", rec.to_json()
  except Exception as e:  # reported and skipped by the parent
    return "error", (e.reason if isinstance(e, meshio.MeshError)
                     else f"{type(e).__name__}: {e}")


def _run_jobs(fn, jobs: list, workers: int, desc: str, unit: str) -> list:
  """fn over jobs, in order; in `workers` spawned processes when > 1."""
  if workers > 1 and len(jobs) > 1:
    import concurrent.futures as cf
    import multiprocessing as mp
    # spawn, not fork: the parent may hold JAX / native thread pools.
    with cf.ProcessPoolExecutor(min(workers, len(jobs)),
                                mp_context=mp.get_context("spawn")) as ex:
      return list(progress(ex.map(fn, jobs), desc=desc, total=len(jobs), unit=unit))
  return [fn(job) for job in progress(jobs, desc=desc, unit=unit)]


def import_meshes(src_dir: str | pathlib.Path, out_dir: str | pathlib.Path,
                  scale: float | None = None, seed: int = 0, split: str = "train",
                  config_overrides=None, workers: int = 1) -> pathlib.Path:
  """Imports a folder of user meshes (or a DexGraspNet tree) as a dataset.

  Each mesh is repaired (see `meshio.repair_mesh`), centred on its bounding-box
  centre and scaled so that config `imports.scale_extent` (default: half the
  bounding-box diagonal) equals `scale`, or a seeded per-object choice from
  `imports.scales` (the paper's {0.06, 0.08, 0.10, 0.12, 0.15} m). User meshes
  have no part labels: face_part is -1 and part_names is []. A bad file is
  skipped with a warning, listed at the end and under "skipped" in the manifest.

  Args:
    src_dir: the folder of meshes.
    out_dir: the dataset directory.
    scale: the target scale in metres, or None for the seeded choice.
    seed: seeds the per-object scale choice.
    split: the split recorded for every object.
    config_overrides: dotted-key overrides of `default_config()`.
    workers: processes importing meshes in parallel (same bytes for any count).

  Returns:
    The manifest path.

  Raises:
    ValueError: `src_dir` is not a folder, a bad split or scale.
  """
  from second_grasp_jax.objects import meshio
  cfg = _cfg(config_overrides)
  if split not in SPLITS:
    raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
  if scale is not None and not (np.isfinite(scale) and scale > 0):
    raise ValueError(f"scale must be a positive number of metres, got {scale}")
  if workers < 1:
    raise ValueError(f"workers must be >= 1, got {workers}")
  src, out = pathlib.Path(src_dir), pathlib.Path(out_dir)
  sources = list(meshio.iter_sources(src))
  out.mkdir(parents=True, exist_ok=True)
  jobs = [(str(out), object_id, str(path), path.relative_to(src).as_posix(), category,
           scale if scale is not None else _choose_scale(seed, object_id, cfg.imports.scales),
           split, cfg.to_dict()) for object_id, path, category in sources]
  outcomes = _run_jobs(_import_one_worker, jobs, workers, desc="import", unit="mesh")
  records, skipped = [], []
  for job, (status, value) in zip(jobs, outcomes):
    if status == "ok":
      records.append(ObjectRecord.from_json(value, out))
    else:  # one bad file never kills the batch
      warn(f"skipping {job[3]}: {value}")
      skipped.append(dict(source=job[3], reason=value))
  _report_skipped(skipped)
  return _write_manifest(out, records, skipped, kind="import", seed=seed,
                         scale=scale, config=cfg.to_dict())
