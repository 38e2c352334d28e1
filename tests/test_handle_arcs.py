"""collision.handle_arcs: loop handles cut along their curve, boxes kept out
of the loop's opening (objects/collision.py)."""
import importlib.util
import pathlib
import types

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from second_grasp_jax.config import ConfigDict, apply_overrides
from second_grasp_jax.objects import categories, collision, dataset

_PATH = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "handle_clearance.py"
_spec = importlib.util.spec_from_file_location("handle_clearance", _PATH)
hc = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(hc)


def _cfg(**collision_keys) -> ConfigDict:
  return apply_overrides(dataset.default_config(),
                         {f"collision.{k}": v for k, v in collision_keys.items()})


def _c_ring(gap_deg: float = 90.0, major: float = 0.03, minor: float = 0.006):
  """A torus in the xy-plane and its faces outside a gap of `gap_deg` centred
  on -x: a C-shaped handle whose far side is +x."""
  mesh = trimesh.creation.torus(major, minor, major_sections=96, minor_sections=16)
  c = mesh.triangles_center
  angle = np.degrees(np.arctan2(c[:, 1], c[:, 0]))  # 180 = -x
  return mesh, np.abs(angle) < 180.0 - gap_deg / 2


def test_a_c_ring_is_cut_into_equal_sectors_about_its_opening():
  mesh, handle = _c_ring()
  loop = collision.loop_handle_arcs(mesh, handle, 3)
  assert loop is not None and len(loop["pieces"]) == 3
  # each piece spans its own 90 degree sector of the 270 the C covers (in
  # either order: the plane's axes have no handedness), the faces' vertices
  # reaching a face's width (3.75 degrees) past the sector's edge
  sectors = []
  for piece in loop["pieces"]:
    # measured from the gap's middle (-x): the C runs from 45 to 315 degrees
    angle = np.mod(np.degrees(np.arctan2(piece[:, 1], piece[:, 0])) - 180.0, 360.0) - 45.0
    j = int(np.median(angle) // 90)
    assert angle.min() > 90.0 * j - 4 and angle.max() < 90.0 * (j + 1) + 4, angle
    sectors.append(j)
  assert sorted(sectors) == [0, 1, 2]
  # the frame's first axis points at the C's far side (+x), the second is the
  # ring's normal
  np.testing.assert_allclose(np.abs(loop["frame"][:, 0] @ [1, 0, 0]), 1.0, atol=0.02)
  np.testing.assert_allclose(np.abs(loop["frame"][:, 1] @ [0, 0, 1]), 1.0, atol=1e-6)
  np.testing.assert_allclose(loop["frame"].T @ loop["frame"], np.eye(3), atol=1e-9)
  # the opening's points lie in the hole, in the ring's plane
  r = np.linalg.norm(loop["opening"][:, :2], axis=1)
  assert len(r) > 100 and r.max() < 0.03 - 0.006 + 0.001
  np.testing.assert_allclose(loop["opening"][:, 2], 0.0, atol=1e-9)


def test_a_straight_handle_is_no_loop_and_keeps_the_default_proxies():
  mesh, handle = _c_ring(gap_deg=250.0)  # 110 degrees of the ring: no loop
  assert collision.loop_handle_arcs(mesh, handle, 4) is None
  lm, _ = categories.generate("pan", 0)
  pan, face_part = lm.to_trimesh(), np.asarray(lm.face_part)
  h = list(lm.part_names).index("handle")
  assert collision.loop_handle_arcs(pan, face_part == h, 4) is None
  cfg = _cfg(method="parts")
  off, _ = collision.build_collision(pan, face_part, cfg.collision, cfg.mass, handle_part=h)
  cfg_on = _cfg(method="parts", handle_arcs=4)
  on, _ = collision.build_collision(pan, face_part, cfg_on.collision, cfg_on.mass,
                                    handle_part=h)
  for key in off:
    np.testing.assert_array_equal(on[key], off[key], err_msg=key)


@pytest.fixture(scope="module")
def mug3():
  """Procedural mug 3 with the 'parts' decomposition (no CoACD): its one-hull
  handle closes the loop (tests/test_handle_clearance.py), with and without arcs."""
  lm, _ = categories.generate("mug", 3)
  mesh, face_part = lm.to_trimesh(), np.asarray(lm.face_part)
  h = list(lm.part_names).index("handle")
  built = {}
  for n in (0, 4):
    cfg = _cfg(method="parts", handle_arcs=n)
    built[n], _ = collision.build_collision(mesh, face_part, cfg.collision, cfg.mass,
                                            handle_part=h)
  return mesh, face_part, h, built


def test_arcs_open_the_loop_a_one_piece_handle_closes(mug3, tmp_path):
  mesh, face_part, h, built = mug3
  record = types.SimpleNamespace(source="procedural:mug", category="mug", seed=3,
                                 part_names=[])
  m = {}
  for n, arrays in built.items():
    np.savez(tmp_path / f"{n}.npz", **arrays)
    m[n] = hc.measure(tmp_path, record, tmp_path / f"{n}.npz", 0.0005)
  assert m[0]["proxy_clearance_mm"] == 0.0
  # 8.8 mm measured at 0.5 mm cells; the mesh leaves 9.2
  assert m[4]["proxy_clearance_mm"] > 8.0
  assert m[4]["proxy_clearance_mm"] <= m[4]["mesh_clearance_mm"] + 0.5
  assert m[4]["boxes"] <= 8
  # the mass properties come from the mesh, not the pieces
  for key in ("mass", "com", "inertia"):
    np.testing.assert_array_equal(built[4][key], built[0][key])


def test_the_boxes_still_hold_the_whole_mesh(mug3):
  """Cutting the handle and dropping its points from the other pieces leaves
  no part of the mesh outside the boxes (up to the vertex cap's shrinkage)."""
  mesh, _, _, built = mug3
  for n, arrays in built.items():
    grown = np.where(np.any(arrays["box_half"] > 0, axis=1, keepdims=True),
                     arrays["box_half"] + 0.001, 0.0)
    inside = hc.inside_boxes(np.asarray(mesh.vertices), arrays["box_center"],
                             arrays["box_quat"], grown)
    assert inside.all(), (n, int((~inside).sum()))


def test_box_in_frame_is_the_tightest_box_with_those_axes():
  rng = np.random.default_rng(0)
  points = rng.normal(size=(200, 3)) * [0.03, 0.01, 0.02] + [0.1, -0.2, 0.3]
  rot = Rotation.random(random_state=1).as_matrix()
  centre, quat, half = collision.box_in_frame(points, rot)
  back = Rotation.from_quat(quat[[1, 2, 3, 0]]).as_matrix()
  np.testing.assert_allclose(back, rot, atol=1e-9)
  local = (points - centre) @ rot
  np.testing.assert_allclose(local.max(0), half, atol=1e-12)
  np.testing.assert_allclose(local.min(0), -half, atol=1e-12)
  # a left-handed frame gets one axis flipped: the same box, a proper rotation
  flipped = rot * [1.0, 1.0, -1.0]
  c2, q2, h2 = collision.box_in_frame(points, flipped)
  np.testing.assert_allclose(c2, centre, atol=1e-12)
  np.testing.assert_allclose(h2, half, atol=1e-12)
  assert collision._count_inside(points, c2, q2, h2 + 1e-12) == len(points)


def test_a_box_that_holds_the_keep_out_points_is_turned_to_the_frame():
  """A quarter arc's minimum box sticks out past the arc's square at its
  corners; a point there is kept out by the box along x and y."""
  t = np.linspace(0.0, np.pi / 2, 40)
  arc = np.concatenate([np.stack([0.05 * np.cos(t), 0.05 * np.sin(t), np.full_like(t, z)], 1)
                        for z in (-0.002, 0.002)])
  keep_out = np.array([[1.1 * 0.05, 0.25 * 0.05, 0.0]])
  plain = collision.pack_pieces([arc], 2, 64, 0.0005)
  assert collision._count_inside(keep_out, plain["box_center"][0], plain["box_quat"][0],
                                 plain["box_half"][0]) == 1
  kept = collision.pack_pieces([arc], 2, 64, 0.0005, keep_out=keep_out, frame=np.eye(3))
  assert collision._count_inside(keep_out, kept["box_center"][0], kept["box_quat"][0],
                                 kept["box_half"][0]) == 0
  np.testing.assert_allclose(kept["box_quat"][0], [1, 0, 0, 0], atol=1e-9)
  # padding rows stay padding
  assert not kept["box_half"][1].any()


def test_too_many_arcs_for_the_piece_budget_is_refused(mug3):
  mesh, face_part, h, _ = mug3
  cfg = _cfg(method="parts", handle_arcs=8)
  with pytest.raises(ValueError, match="handle_arcs=8"):
    collision.build_collision(mesh, face_part, cfg.collision, cfg.mass, handle_part=h)


def test_make_dataset_gives_the_handle_its_arcs_and_off_keeps_the_fingerprint(tmp_path):
  """The dataset passes each object's handle part; the setting joins the
  record's fingerprint only when on."""
  over = {"collision.method": "parts"}
  on = dataset.make_dataset(tmp_path / "on", 1, 0, categories=["mug"],
                            config_overrides={**over, "collision.handle_arcs": 4})
  off = dataset.make_dataset(tmp_path / "off", 1, 0, categories=["mug"],
                             config_overrides=over)
  rec_on = dataset.load_manifest(on).objects[0]
  rec_off = dataset.load_manifest(off).objects[0]
  assert rec_on.fingerprint != rec_off.fingerprint
  lm, _ = categories.generate("mug", int(rec_on.seed))
  cfg = _cfg(method="parts", handle_arcs=4)
  want, _ = collision.build_collision(lm.to_trimesh(), np.asarray(lm.face_part),
                                      cfg.collision, cfg.mass,
                                      handle_part=list(lm.part_names).index("handle"))
  got = rec_on.collision()
  for key in ("box_center", "box_half", "box_quat"):
    np.testing.assert_allclose(got[key], want[key], atol=1e-7, err_msg=key)
  assert "handle_arcs" not in dataset._collision_key(_cfg())
  assert dataset._collision_key(_cfg(handle_arcs=4))["handle_arcs"] == 4


@pytest.mark.parametrize("category,is_loop", [
    ("mug", True), ("kettle", True), ("pan", False), ("hammer", False),
    ("knife", False), ("screwdriver", False), ("spatula", False)])
def test_only_mugs_and_kettles_have_loop_handles(category, is_loop):
  """A solid handle's projected surface surrounds its own inside (a
  screwdriver's axis), so the centre must be outside the mesh as well."""
  for seed in range(2):
    lm, _ = categories.generate(category, seed)
    face_part = np.asarray(lm.face_part)
    loop = collision.loop_handle_arcs(lm.to_trimesh(),
                                      face_part == list(lm.part_names).index("handle"), 4)
    assert (loop is not None) == is_loop, (category, seed)


def test_without_handle_keeps_the_body_a_cut_piece_covered():
  """A CoACD piece's corners lie on its cuts, not on the mesh: dropping its
  handle-side corners must not drop the body that only it covered."""
  mesh = trimesh.creation.box([1.0, 1.0, 1.0]).subdivide().subdivide()
  handle = np.all(mesh.vertices[mesh.faces][:, :, 0] > 0.49, axis=1)  # the +x face
  cut = np.array([[0.2, y, z] for y in (-0.5, 0.5) for z in (-0.5, 0.5)])  # not vertices
  outer = np.array([[0.5, y, z] for y in (-0.5, 0.5) for z in (-0.5, 0.5)])  # handle's
  rest = np.array([[-0.5, y, z] for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
  pieces = [np.concatenate([cut, outer]), np.concatenate([rest, cut])]
  kept = collision.without_handle(pieces, mesh, handle)
  assert len(kept) == 2
  handle_verts = np.unique(mesh.faces[handle])
  body = np.delete(np.asarray(mesh.vertices), handle_verts, axis=0)
  covered = np.zeros(len(body), bool)
  for piece in kept:
    covered |= collision._inside_hull(body, piece, 1e-9)
  assert covered.all()
  # the handle's own vertices (x = 0.5) are gone from the pieces
  assert all(piece[:, 0].max() < 0.5 - 1e-9 for piece in kept)


def test_a_full_piece_budget_leaves_room_for_the_arcs(mug3):
  """Eight precomputed pieces (CoACD's maximum) with four arcs: the other
  pieces are merged into the four slots left."""
  mesh, face_part, h, _ = mug3
  verts = np.asarray(mesh.vertices)
  body = verts[np.unique(mesh.faces[face_part != h])]
  z = np.quantile(body[:, 2], np.linspace(0, 1, 8))
  pieces = [body[(body[:, 2] >= lo) & (body[:, 2] <= hi)] for lo, hi in zip(z[:-1], z[1:])]
  pieces.append(verts[np.unique(mesh.faces[face_part == h])])
  assert len(pieces) == 8
  cfg = _cfg(handle_arcs=4)
  arrays, method = collision.build_collision(mesh, face_part, cfg.collision, cfg.mass,
                                             pieces=pieces, handle_part=h)
  assert method == "source_pieces"
  assert int(np.sum(np.any(arrays["box_half"] > 0, axis=1))) == 8


@pytest.mark.parametrize("bad", [1, -1, 8, 2.5])
def test_a_bad_handle_arcs_setting_is_refused_before_any_object(tmp_path, bad):
  with pytest.raises(ValueError, match="collision.handle_arcs"):
    dataset.make_dataset(tmp_path, 1, 0, categories=["bottle"],
                         config_overrides={"collision.handle_arcs": bad})
  assert not (tmp_path / "bottle_0000").exists()


def test_the_proxies_do_not_follow_the_svds_signs(mug3, monkeypatch):
  """Another LAPACK may return the plane's axes with other signs."""
  mesh, face_part, h, built = mug3
  svd = np.linalg.svd
  def first_axis_flipped(*a, **k):  # a reflection of the plane: the arcs' order turns
    u, s, vt = svd(*a, **k)
    return u, s, vt * np.array([-1.0] + [1.0] * (len(vt) - 1))[:, None]
  monkeypatch.setattr(np.linalg, "svd", first_axis_flipped)
  cfg = _cfg(method="parts", handle_arcs=4)
  flipped, _ = collision.build_collision(mesh, face_part, cfg.collision, cfg.mass,
                                         handle_part=h)
  for key in built[4]:
    np.testing.assert_array_equal(flipped[key], built[4][key], err_msg=key)


def test_the_pipeline_refuses_a_bad_handle_arcs_by_its_own_key():
  from second_grasp_jax.train import config
  assert config.load("cpu-smoke", ["objects.collision_handle_arcs=4"])
  with pytest.raises(ValueError, match="objects.collision_handle_arcs"):
    config.load("cpu-smoke", ["objects.collision_handle_arcs=1"])
