"""scripts/handle_clearance.py: the loop opening, the clearance, box and piece tests."""
import importlib.util
import pathlib
import types

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from second_grasp_jax.config import ConfigDict
from second_grasp_jax.objects import categories, collision, dataset

_PATH = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "handle_clearance.py"
_spec = importlib.util.spec_from_file_location("handle_clearance", _PATH)
hc = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(hc)


def _disc(shape, centre, radius):
  i, j = np.indices(shape)
  return np.hypot(i - centre[0], j - centre[1]) <= radius


def test_a_ring_encloses_its_hole_and_a_cup_encloses_nothing():
  ring = _disc((61, 61), (30, 30), 25) & ~_disc((61, 61), (30, 30), 10)
  opening = hc.loop_opening(ring)
  np.testing.assert_array_equal(opening, _disc((61, 61), (30, 30), 10))
  # the largest free disc centred in the hole reaches the ring's inner edge
  # (10 cells; the estimate is up to half a cell short, never long)
  assert hc.clearance_in(opening, ring, 0.001) == pytest.approx(0.0098, abs=0.0003)
  cup = ring.copy()
  cup[:30, 26:35] = False  # cut the ring open: the hole joins the outside
  assert not hc.loop_opening(cup).any()
  assert hc.clearance_in(hc.loop_opening(cup), cup, 0.001) == 0.0


def test_only_openings_bordering_the_handle_count():
  """A pan sliced level with its handle: the pan's inside is enclosed by its
  wall, not by the handle, so it is no loop."""
  wall = _disc((61, 61), (30, 30), 25) & ~_disc((61, 61), (30, 30), 20)
  far_handle = np.zeros_like(wall)
  far_handle[28:33, 56:61] = True  # solid, outside the wall
  solid = wall | far_handle
  assert hc.loop_opening(solid).any()
  assert not hc.loop_opening(solid, far_handle).any()
  stub = wall & (np.indices(wall.shape)[1] > 52)  # the handle's end: a sliver of the rim
  assert not hc.loop_opening(wall, stub).any()
  half = wall & (np.indices(wall.shape)[1] > 30)  # half the rim is handle: a loop
  np.testing.assert_array_equal(hc.loop_opening(wall, half), hc.loop_opening(wall))


def test_a_bar_across_the_hole_shrinks_the_clearance():
  ring = _disc((61, 61), (30, 30), 25) & ~_disc((61, 61), (30, 30), 10)
  opening = hc.loop_opening(ring)
  barred = ring | (np.abs(np.indices(ring.shape)[0] - 30) <= 1)
  assert hc.clearance_in(opening, barred, 0.001) < 0.6 * hc.clearance_in(opening, ring, 0.001)


def test_inside_boxes_follows_each_box_rotation_and_skips_padding():
  rot = Rotation.from_euler("z", 45, degrees=True)
  quat_wxyz = np.roll(rot.as_quat(), 1)
  centre, half = np.array([0.1, 0.0, 0.0]), np.array([0.02, 0.01, 0.01])
  points = np.array([centre + rot.apply([0.019, 0, 0]),   # inside, along the turned x
                     centre + [0.019, 0, 0],              # outside: the turned box is narrow here
                     [0.0, 0.0, 0.0]])                    # in the padding box's centre
  inside = hc.inside_boxes(points, np.stack([centre, np.zeros(3)]),
                           np.stack([quat_wxyz, [1.0, 0, 0, 0]]), np.stack([half, np.zeros(3)]))
  np.testing.assert_array_equal(inside, [True, False, False])


def test_a_square_window_between_turned_boxes_has_its_half_width():
  """Four boxes frame a 17.2 mm window in a tilted plane: the clearance is its
  half-width, 8.6 mm, to within half a grid cell."""
  rot = Rotation.from_euler("xyz", [30, -20, 50], degrees=True)
  axes = rot.as_matrix().T[:2]  # the plane's two in-plane axes (object frame)
  origin = np.array([0.01, -0.02, 0.03])
  w, t = 0.0086, 0.01  # window half-width, frame bar half-thickness
  local = [([0, w + t, 0], [w + 2 * t, t, t]), ([0, -w - t, 0], [w + 2 * t, t, t]),
           ([w + t, 0, 0], [t, w + 2 * t, t]), ([-w - t, 0, 0], [t, w + 2 * t, t])]
  centers = np.array([origin + rot.apply(c) for c, _ in local])
  halves = np.array([h for _, h in local])
  quats = np.tile(np.roll(rot.as_quat(), 1), (4, 1))
  res = 0.0005
  pts, shape = hc.plane_grid(origin, axes, np.array([-0.04, -0.04]), np.array([0.04, 0.04]), res)
  solid = hc.inside_boxes(pts, centers, quats, halves).reshape(shape)
  got = hc.clearance_in(hc.loop_opening(solid), solid, res)
  assert abs(got - w) <= 0.5 * res + 1e-9


def test_inside_pieces_is_the_hull_of_each_piece():
  cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
  verts = np.zeros((2, 10, 3))
  verts[0, :8] = cube
  verts[1, :3] = [[5, 5, 5], [6, 5, 5], [5, 6, 5]]  # too few for a solid
  points = np.array([[0.5, 0.5, 0.5], [1.2, 0.5, 0.5], [5.2, 5.2, 5.0]])
  np.testing.assert_array_equal(hc.inside_pieces(points, verts, np.array([8, 3])),
                                [True, False, False])


def _parts_proxies(category, seed, path):
  """(record, arrays): a procedural object's record and its 'parts' collision
  arrays (a hull per labelled part; no CoACD), saved to `path`."""
  record = types.SimpleNamespace(source=f"procedural:{category}", category=category,
                                 seed=seed, part_names=[])
  lm, _ = categories.generate(category, seed)
  cfg = dataset.default_config()
  col_cfg = ConfigDict({**cfg.collision.to_dict(), "method": "parts"})
  arrays, _ = collision.build_collision(lm.to_trimesh(), np.asarray(lm.face_part), col_cfg,
                                        cfg.mass)
  np.savez(path, **arrays)
  return record, arrays


def test_a_mug_handle_hull_closes_the_loop_the_mesh_leaves_open(tmp_path):
  """The 'parts' decomposition boxes the whole handle as one hull: the mesh
  lets a finger through its loop, that proxy does not."""
  record, arrays = _parts_proxies("mug", 3, tmp_path / "collision.npz")
  m = hc.measure(tmp_path, record, tmp_path / "collision.npz", 0.001)
  assert m["mesh_clearance_mm"] > 5.0
  assert m["pieces_clearance_mm"] == 0.0 and m["proxy_clearance_mm"] == 0.0
  # boxes hold their pieces, so they never leave more room than the pieces
  assert m["proxy_clearance_mm"] <= m["pieces_clearance_mm"] + 1e-9
  # without the handle's box the boxes leave the loop open; the pieces still close it
  handle_box = int(np.argmax(arrays["box_center"][:, 0]))  # the handle leaves along +x
  arrays["box_half"][handle_box] = 0.0
  np.savez(tmp_path / "collision.npz", **arrays)
  m = hc.measure(tmp_path, record, tmp_path / "collision.npz", 0.001)
  assert m["pieces_clearance_mm"] == 0.0 and m["proxy_clearance_mm"] > 1.0


def test_a_pan_has_no_loop(tmp_path):
  record, _ = _parts_proxies("pan", 0, tmp_path / "collision.npz")
  assert hc.measure(tmp_path, record, tmp_path / "collision.npz", 0.002)["mesh_clearance_mm"] == 0


def test_a_record_of_another_mesh_is_refused(tmp_path):
  """A record whose mesh hash is not the regenerated mesh's (a changed
  generator) is named, not measured against stale proxies."""
  record = types.SimpleNamespace(source="procedural:mug", category="mug", seed=3,
                                 part_names=[], hashes={"mesh": "0" * 64})
  with pytest.raises(ValueError, match="not the one"):
    hc.measure(tmp_path, record, tmp_path / "collision.npz", 0.002)


def test_an_object_without_a_handle_is_skipped(tmp_path):
  record = types.SimpleNamespace(source="procedural:bottle", category="bottle", seed=0,
                                 part_names=[])
  assert hc.measure(tmp_path, record, tmp_path / "missing.npz", 0.002) is None


def test_a_missing_objects_folder_is_named(tmp_path, capsys):
  with pytest.raises(SystemExit):
    hc.parse_args([str(tmp_path / "nope")])
  assert "nope" in capsys.readouterr().err
