"""Geometric proposer, GrabCut / box / SAM2 (fake predictor) masks, and
`propose_and_segment` end to end on a toy mug."""

import numpy as np
import pytest
import trimesh

from second_grasp_jax import config as config_lib
from second_grasp_jax.contact import proposals, proposer_geometric, quality, render, segment
from second_grasp_jax.objects import categories

SIZE = 96


def toy_mug():
  """An upright cylinder body with a box handle on +x (0 = body, 1 = handle)."""
  body = trimesh.creation.cylinder(radius=0.035, height=0.10, sections=32)
  handle = trimesh.creation.box((0.03, 0.012, 0.06))
  handle.apply_translation((0.05, 0.0, 0.0))
  mesh = trimesh.util.concatenate([body, handle])
  mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
  sub, idx = mesh.subdivide_to_size(0.01, return_index=True)
  labels = np.r_[np.zeros(len(body.faces)), np.ones(len(handle.faces))][idx]
  return sub, labels.astype(np.int32)


def toy_hammer():
  """A vertical handle with a wide head on top (0 = handle, 1 = head)."""
  handle = trimesh.creation.box((0.025, 0.02, 0.25))
  head = trimesh.creation.box((0.11, 0.03, 0.03))
  head.apply_translation((0.0, 0.0, 0.14))
  mesh = trimesh.util.concatenate([handle, head])
  sub, idx = mesh.subdivide_to_size(0.01, return_index=True)
  labels = np.r_[np.zeros(len(handle.faces)), np.ones(len(head.faces))][idx]
  return sub, labels.astype(np.int32)


@pytest.fixture(scope="module")
def cfg():
  return proposals.default_config()


@pytest.fixture(scope="module")
def mug():
  mesh, labels = toy_mug()
  rcfg = config_lib.apply_overrides(render.default_config(),
                                    {"width": SIZE, "height": SIZE})
  return mesh, labels, render.render_views(mesh, labels, rcfg)


def _best_iou(mesh, labels, seg, part):
  a = mesh.area_faces
  gt = labels == part
  return max(a[gt & (seg == k)].sum() / a[gt | (seg == k)].sum()
             for k in range(seg.max() + 1))


@pytest.mark.parametrize("make", [toy_mug, toy_hammer])
def test_segments_match_ground_truth_parts(cfg, make):
  mesh, labels = make()
  seg, parts = proposer_geometric.segment_mesh(mesh, cfg.geometric)
  assert seg.shape == (len(mesh.faces),) and 2 <= len(parts) <= 4
  assert {p["name"] for p in parts}.issuperset(
      {"handle"} if make is toy_mug else {"handle", "head"})
  for part in (0, 1):
    assert _best_iou(mesh, labels, seg, part) > 0.6
  # Deterministic for a seed.
  seg2, _ = proposer_geometric.segment_mesh(mesh, cfg.geometric)
  np.testing.assert_array_equal(seg, seg2)


def _name_match(category: str, seed: int, cfg) -> dict[str, dict[str, float]]:
  """`quality.segment_name_match` of one procedural object's proposal."""
  lm, _ = categories.generate(category, seed)
  mesh = lm.to_trimesh()
  seg, parts = proposer_geometric.segment_mesh(mesh, cfg.geometric)
  return quality.segment_name_match(seg, [p["name"] for p in parts],
                                        mesh.area_faces, lm.face_part, lm.part_names)


@pytest.mark.parametrize("category,seed,names", [
    # A knife's blade can hold more surface than its handle (seeds 0-3 all
    # named the blade "handle" before the flat-main-part rule).
    ("knife", 0, ("handle", "blade")), ("knife", 3, ("handle", "blade")),
    # A spatula sliced as one long part with its blade as protrusions (seeds 0
    # and 2 named the blade "handle", "spout", "nozzle").
    ("spatula", 0, ("blade",)), ("spatula", 2, ("blade",)),
    ("mug", 0, ("handle", "body")),
    # A tall bottle's body was called "handle" (seeds 1 and 3) and a kettle's
    # lid "cap" (all four seeds 0-3).
    ("bottle", 1, ("body",)), ("bottle", 3, ("body",)), ("kettle", 0, ("lid",)),
    # A screwdriver's shaft past the handle's narrowing was called "tip".
    ("screwdriver", 1, ("handle", "shaft")), ("screwdriver", 2, ("shaft",)),
    # A wine glass's bowl was "body" and "neck"; a spray bottle's head "lid".
    ("wine_glass", 1, ("bowl", "stem")), ("spray_bottle", 2, ("nozzle",)),
    # A standing flashlight was cut across its axis (its head's sides called
    # "base" and "cap"); it is cut along it, its round tube named "body" and
    # not "handle", which a hammer's (not round) handle stays.
    ("flashlight", 1, ("body", "head")), ("flashlight", 3, ("body", "head")),
    ("hammer", 1, ("handle", "head")),
    # A bottle's shoulder (the taper to its neck) was called "neck".
    ("bottle", 0, ("neck", "body")),
    # Lids and caps barely wider than what they sit on: the profile missed
    # them (box seeds 0-3, jar seeds 2-4, bottle seed 3's cap was 37 % neck);
    # the overhang under them cuts. Box seed 4 guards the band between the
    # overhang and the lid's filled top face, which split the lid in two.
    ("box", 2, ("lid", "body")), ("box", 4, ("lid",)), ("jar", 2, ("lid",)),
    ("jar", 3, ("lid", "body")), ("bottle", 3, ("cap",)),
    # A spray trigger hangs off the neck under the head: a circle fit on the
    # neck's slices followed the trigger, so it was never found (0 of 20).
    ("spray_bottle", 0, ("trigger", "nozzle", "body")), ("spray_bottle", 4, ("trigger",))])
def test_part_names_point_at_the_named_part(cfg, category, seed, names):
  got = _name_match(category, seed, cfg)
  for name in names:
    assert got.get(name, {"precision": 0.0})["precision"] > 0.8, (name, got)


def test_only_a_neck_under_a_head_has_a_trigger(cfg):
  # A kettle's narrow top, which its handle and spout rise past, carries
  # nothing: its pieces there are no trigger, and nothing else has one.
  for category in categories.CATEGORIES:
    if category == "spray_bottle":
      continue
    for seed in range(2):
      lm, _ = categories.generate(category, seed)
      _, parts = proposer_geometric.segment_mesh(lm.to_trimesh(), cfg.geometric)
      assert "trigger" not in {p["name"] for p in parts}, (category, seed)


@pytest.mark.parametrize("category,seed", [
    # The gpu preset's box_0000: a flat top slice (its lid) on a square body
    # (roundness 0.52), which the nozzle rule without its roundness test named
    # "nozzle".
    ("box", 2905613291),
    # Its spatula_0008: a handle under a flat blade sliced along a tilted
    # axis, which the stem and bowl rules without their roundness test named
    # "stem" and "bowl".
    ("spatula", 1076076509),
    ("jar", 0), ("jar", 1), ("bottle", 0), ("kettle", 0)])
def test_round_lids_and_boxes_are_no_nozzle_or_bowl(cfg, category, seed):
  # The nozzle rule wants a round body under a flat top piece, the bowl rule a
  # round body on a stem: a box's flat lid slice, a spatula's blade and round
  # lids and caps are neither.
  lm, _ = categories.generate(category, seed)
  _, parts = proposer_geometric.segment_mesh(lm.to_trimesh(), cfg.geometric)
  names = {p["name"] for p in parts}
  assert not names & {"nozzle", "bowl", "stem"}, (category, seed, names)


@pytest.mark.parametrize("category,seed,name,min_recall", [
    # Seeds 0 and 2 cut the blade into three side protrusions, "blade",
    # "blade 2" and "blade 3", of which "blade" held 24 % and 7 % of it.
    ("spatula", 0, "blade", 0.45), ("spatula", 2, "blade", 0.2),
    ("knife", 0, "blade", 0.95), ("hammer", 0, "head", 0.95),
    # The shoulder is the body's, not a "neck" of its own (recall 0.89 before).
    ("bottle", 0, "body", 0.95),
    # The gpu preset's pan_0003: its handle leaves the body as two patches,
    # which were two parts, "handle" (recall 0.37) and "spout"; they are one.
    ("pan", 4219809602, "handle", 0.5)])
def test_one_part_per_name(cfg, category, seed, name, min_recall):
  lm, _ = categories.generate(category, seed)
  mesh = lm.to_trimesh()
  seg, parts = proposer_geometric.segment_mesh(mesh, cfg.geometric)
  areas = mesh.area_faces
  # The merged parts still cover the surface, and their fields match their faces.
  assert sorted(set(seg.tolist())) == list(range(len(parts)))
  for k, p in enumerate(parts):
    assert p["area_fraction"] == pytest.approx(areas[seg == k].sum() / areas.sum())
  assert _name_match(category, seed, cfg)[name]["recall"] > min_recall


@pytest.mark.parametrize("category,low", [("wine_glass", "base"), ("can", "bottom")])
def test_parts_lying_on_the_table_are_not_proposed(cfg, category, low):
  # A wine glass's foot (0.3-0.5 cm tall) and a can's flat bottom were proposed
  # as intents that no fingertip can hold (seed 0's glass is cut differently).
  lm, _ = categories.generate(category, 1)
  mesh = lm.to_trimesh()
  _, parts = proposer_geometric.segment_mesh(mesh, cfg.geometric)
  ok = proposer_geometric.graspable(parts, cfg.geometric.min_top_height)
  by_name = {p["name"]: k for k, p in enumerate(parts)}
  assert not ok[by_name[low]], parts
  assert sum(ok) == len(parts) - 1
  z = mesh.vertices[:, 2]
  assert max(p["top_height"] for p in parts) == pytest.approx(z.max() - z.min())


def test_parts_lying_on_the_table_get_no_intent():
  # Two parts, one per face half; every pixel of all four views sees both.
  face_segment = np.array([0, 0, 1, 1])
  parts = [{"name": "base", "kind": "slice", "strength": 0.5, "area_fraction": 0.5,
            "top_height": 0.005},
           {"name": "body", "kind": "slice", "strength": 0.5, "area_fraction": 0.5,
            "top_height": 0.08}]
  face_index = np.tile(np.repeat(np.arange(4), 16)[None, :, None], (4, 1, 16))
  views = {"face_index": face_index}
  names = lambda h: [i["part"] for i in proposer_geometric.proposals_from_segments(
      face_segment, parts, views, min_top_height=h)["intents"]]
  assert names(0.0) == ["base", "body"]
  assert names(0.02) == ["body"]


def test_a_flat_object_keeps_its_tallest_part():
  parts = [{"top_height": 0.004}, {"top_height": 0.012}, {"top_height": 0.008}]
  assert proposer_geometric.graspable(parts, 0.02) == [False, True, False]
  assert proposer_geometric.graspable(parts, 0.01) == [False, True, False]
  assert proposer_geometric.graspable([], 0.02) == []


@pytest.mark.parametrize("category", ["knife", "pan"])
def test_every_part_holds_the_minimum_area(cfg, category):
  # Cuts are sized on area samples, faces go to the slice of their centroid:
  # without the face-area merge a knife's tip slice held 0.5 % of the surface.
  for seed in range(4):
    lm, _ = categories.generate(category, seed)
    _, parts = proposer_geometric.segment_mesh(lm.to_trimesh(), cfg.geometric)
    small = [(p["name"], round(p["area_fraction"], 4)) for p in parts
             if p["area_fraction"] < cfg.geometric.min_part_fraction]
    assert not small, (category, seed, small)


@pytest.mark.parametrize("seed", [0, 2, 4, 9])
def test_a_mug_is_not_cut_across_its_axis(cfg, seed):
  # Across an upright round body the chords shrink at both ends of a
  # horizontal axis, which read as a cut: these seeds' mugs had a side slice
  # named "cap" or "end". With a handle found off a round body, end-only
  # cuts no longer pick that axis.
  lm, _ = categories.generate("mug", seed)
  _, parts = proposer_geometric.segment_mesh(lm.to_trimesh(), cfg.geometric)
  assert {p["name"] for p in parts} <= {"body", "handle", "base"}, parts


def _overhang_case(ring_centre, ring_height):
  """Face arrays of a column of 20 bins with one downward ring of 2 % of the
  area at `ring_height` (share of the height) around `ring_centre` (m)."""
  n = 400
  t = np.linspace(0.0, 0.1, n)
  down = np.zeros(n, bool)
  ring = np.abs(t - ring_height * 0.1) < 1e-3
  down[ring] = True
  areas = np.ones(n)
  areas[ring] = 0.02 * n / ring.sum()
  q = np.zeros((n, 2))
  q[ring] = ring_centre
  bins = np.linspace(0.0, 0.1, 21)
  return t, t / 0.1, down, q, areas, bins


@pytest.mark.parametrize("centre,height,cuts", [
    ((0.0, 0.0), 0.8, [15]),      # a lid's lip, centred: cut below bin 16
    ((0.03, 0.0), 0.8, []),       # one-sided (a trigger, a switch): no cut
    ((0.0, 0.0), 0.1, []),        # the object's own bottom: no cut
])
def test_overhang_rings_cut_where_lids_sit(centre, height, cuts):
  t, h, down, q, areas, bins = _overhang_case(np.array(centre), height)
  assert proposer_geometric._overhang_cuts(t, h, down, q, areas, bins, 0.06) == cuts


def test_overhang_cuts_merge_with_profile_cuts():
  merge = proposer_geometric._with_overhang_cut
  strong, weak = 0.5, 0.1  # a clear profile jump is log(1.4) = 0.34 or more
  # A weak profile cut beside the overhang gives way to it.
  assert merge([14], [weak], 15, 4) == ([15], [proposer_geometric.OVERHANG_STRENGTH])
  # A clear one at the overhang already cuts there.
  assert merge([15], [strong], 15, 4) is None
  # Any cut up to two slices above is dropped (a box lid's filled top face),
  # a clear one two slices below kept (a bottle's neck under its cap).
  assert merge([13, 17], [strong, strong], 15, 4)[0] == [13, 15]
  # No room for another part.
  assert merge([3, 8, 20], [strong] * 3, 15, 4) is None


def test_a_plain_box_is_capped_at_its_top_and_bottom(cfg):
  # No profile cut along any axis: the end caps are taken along the standing
  # axis, not the longest (which named two of its sides "top" and "bottom").
  mesh = trimesh.creation.box((0.1, 0.07, 0.05))
  seg, parts = proposer_geometric.segment_mesh(mesh, cfg.geometric)
  normals = mesh.face_normals
  for k, p in enumerate(parts):
    if p["name"] in ("top", "bottom"):
      z = normals[seg == k][:, 2]
      assert np.all(z > 0.99 if p["name"] == "top" else z < -0.99), (p, z)
  assert {"top", "bottom"} <= {p["name"] for p in parts}


def test_proposer_never_reads_ground_truth(cfg, mug):
  mesh, _, views = mug
  prop = proposer_geometric.GeometricProposer(cfg)
  out = prop.propose("mug", views, mesh)
  scrambled = dict(views, part_id=np.random.default_rng(0).integers(
      -1, 5, views["part_id"].shape).astype(np.int32))
  assert prop.propose("mug", scrambled, mesh)["intents"] == out["intents"]
  assert 2 <= len(out["intents"]) <= 4
  handle = next(i for i in out["intents"] if i["part"] == "handle")
  # The handle (on +x) is seen from the right and hidden from the left.
  assert handle["visibility"]["right"] and not handle["visibility"]["left"]
  x0, y0, x1, y1 = handle["boxes"]["right"]
  assert views["part_id"][3][int(y0):int(y1), int(x0):int(x1)].__eq__(1).mean() > 0.3
  with pytest.raises(ValueError, match="mesh"):
    prop.propose("mug", views, None)


def test_grabcut_masks_inside_box_and_silhouette(cfg, mug):
  mesh, _, views = mug
  intents, masks, conf = proposals.propose_and_segment(mesh, views, cfg,
                                                       object_id="mug")
  K = len(intents)
  assert masks.shape == (K, 4, SIZE, SIZE) and masks.dtype == bool
  assert conf.shape == (K, 4) and np.all((conf >= 0) & (conf <= 1))
  sil = views["depth"] > 0
  assert not (masks & ~sil[None]).any()
  boxes = proposals.boxes_array(intents)
  for k in range(K):
    for i in range(4):
      if np.isnan(boxes[k, i, 0]):
        assert not masks[k, i].any() and conf[k, i] == 0
      else:
        inside = segment.box_mask(boxes[k, i], SIZE, SIZE)
        assert masks[k, i].any() and not (masks[k, i] & ~inside).any()


def test_grabcut_falls_back_on_degenerate_boxes(mug):
  _, _, views = mug
  seg = segment.GrabCutSegmenter(iters=2)
  sil = views["depth"][0] > 0
  v, u = np.nonzero(sil)
  tiny = [u[0], v[0], u[0] + 2, v[0] + 2]
  m = seg.segment(views["rgb"][0], tiny, sil)
  np.testing.assert_array_equal(m, segment.box_mask(tiny, SIZE, SIZE) & sil)
  whole = [0, 0, SIZE, SIZE]  # no certain background: falls back or segments
  m = seg.segment(views["rgb"][0], whole, sil)
  assert m.any() and not (m & ~sil).any()


def test_box_mask_and_box_of_mask_are_inverse():
  m = np.zeros((10, 12), bool)
  m[2:5, 3:9] = True
  box = segment.box_of_mask(m)
  assert box == [3, 2, 9, 5]
  np.testing.assert_array_equal(segment.box_mask(box, 10, 12), m)
  assert segment.box_of_mask(np.zeros((3, 3), bool)) is None


class FakeSam2Predictor:
  """Stands in for SAM2ImagePredictor: the box's left half as the mask."""

  def __init__(self):
    self.images = 0

  def set_image(self, image):
    assert image.ndim == 3 and image.shape[2] == 3
    self.images += 1
    self.shape = image.shape[:2]

  def predict(self, box=None, multimask_output=False):
    x0, y0, x1, y1 = box
    m = np.zeros((1,) + self.shape, np.float32)
    m[0, int(y0):int(y1), int(x0):int((x0 + x1) / 2)] = 1.0
    return m, np.array([0.9]), None


def test_sam2_backend_with_a_fake_predictor(mug):
  _, _, views = mug
  fake = FakeSam2Predictor()
  seg = segment.make_segmenter(config_lib.locked({"backend": "sam2"}), predictor=fake)
  intents = [{"part": "body", "boxes": {"front": [20, 10, 80, 90],
                                        "right": [20, 10, 80, 90]}}]
  masks = seg.segment_intents(views, intents)
  sil = views["depth"] > 0
  assert fake.images == 2
  assert masks[0, 0].any() and not masks[0, 0][:, 50:].any()
  assert not (masks & ~sil[None]).any() and not masks[0, 1 + 1].any()
  with pytest.raises(ValueError, match="sam2"):
    segment.make_segmenter(config_lib.locked({"backend": "sam2", "sam2_checkpoint": "",
                                              "sam2_config": ""}))


def test_sam2_builder_uses_the_documented_api(monkeypatch, tmp_path, mug):
  """`build_sam2(config, checkpoint, device=)` + `SAM2ImagePredictor(model)`,
  with stand-in `sam2` modules (the real package is not installed here)."""
  import sys
  import types
  calls = {}
  build_sam = types.ModuleType("sam2.build_sam")
  predictor_mod = types.ModuleType("sam2.sam2_image_predictor")

  def build_sam2(config_file, ckpt_path, device="cuda"):
    calls["build"] = (config_file, ckpt_path, device)
    return "model"

  class SAM2ImagePredictor(FakeSam2Predictor):
    def __init__(self, model):
      super().__init__()
      calls["predictor"] = model

  build_sam.build_sam2 = build_sam2
  predictor_mod.SAM2ImagePredictor = SAM2ImagePredictor
  monkeypatch.setitem(sys.modules, "sam2", types.ModuleType("sam2"))
  monkeypatch.setitem(sys.modules, "sam2.build_sam", build_sam)
  monkeypatch.setitem(sys.modules, "sam2.sam2_image_predictor", predictor_mod)
  ckpt = tmp_path / "sam2.1_hiera_tiny.pt"
  cfg = config_lib.locked({"backend": "sam2", "sam2_checkpoint": str(ckpt),
                           "sam2_config": "configs/sam2.1/sam2.1_hiera_t.yaml",
                           "device": "cpu"})
  with pytest.raises(ValueError, match="does not exist"):
    segment.make_segmenter(cfg)
  ckpt.write_bytes(b"")
  seg = segment.make_segmenter(cfg)
  assert calls == {"build": ("configs/sam2.1/sam2.1_hiera_t.yaml", str(ckpt), "cpu"),
                   "predictor": "model"}
  _, _, views = mug
  masks = seg.segment_intents(views, [{"boxes": {"back": [10, 10, 60, 60]}}])
  assert masks[0, 1].any() and not masks[0, [0, 2, 3]].any()


def test_merged_parts_take_the_largest_piece_and_sum_areas():
  part = lambda name, kind, area, top: {"name": name, "kind": kind, "strength": area,
                                        "area_fraction": area, "top_height": top}
  parts = [part("blade", "slice", 0.1, 0.01), part("handle", "slice", 0.3, 0.02),
           part("blade", "cap", 0.09, 0.05), part("blade", "protrusion", 0.15, 0.03)]
  seg, merged = proposer_geometric._merge_same_names(np.arange(4), parts)
  np.testing.assert_array_equal(seg, [0, 1, 0, 0])
  blade = merged[0]
  # The 0.15 piece is the largest, though smaller than the 0.19 merged before it.
  assert blade["kind"] == "protrusion" and blade["area_fraction"] == pytest.approx(0.34)
  assert blade["strength"] == 0.15 and blade["top_height"] == 0.05
  assert [p["name"] for p in merged] == ["blade", "handle"]
