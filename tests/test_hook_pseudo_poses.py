"""scripts/hook_pseudo_poses.py: found hook grips replace those rows' pseudo poses."""
import importlib.util
import json
import pathlib

import numpy as np
import pytest

_PATH = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "hook_pseudo_poses.py"
_spec = importlib.util.spec_from_file_location("hook_pseudo_poses", _PATH)
hp = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(hp)


def _poses(m=3, nq=8):
  rng = np.random.default_rng(0)
  h = rng.normal(size=(m, nq)).astype(np.float32)
  return {"h": h, "h0": h + 1, "wrist_pos": h[:, :3].copy(), "wrist_rot": h[:, 3:6].copy(),
          "theta": h[:, 6:].copy(), "residual": np.ones(m, np.float32),
          "status": np.zeros(m, np.int8)}


def _search(folder, rows, start="hook", settings=None):
  folder.mkdir(parents=True)
  (folder / "settings.json").write_text(json.dumps(
      settings if settings is not None else {"start": start, "hook_turn": 0.35}))
  (folder / "rows.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
  return folder


def _row(name, found, start, theta, sad=1.0):
  return {"name": name, "found": found, "start_pose": list(start), "best_theta": list(theta),
          "best_sad_cm": sad}


def test_found_grips_are_the_lifting_wrist_with_the_starts_fingers(tmp_path):
  start = np.arange(8, dtype=float) / 10
  theta = [0.01, -0.02, 0.03, 0.1, -0.1, 0.2, 1.5, 0.5]  # squeeze, preshape: not a pose
  a = _search(tmp_path / "a", [_row("mug_0000#1", True, start, theta),
                               _row("mug_0001#1", False, start, theta),
                               _row("mug_0002#1", True, start, theta, sad=4.5),  # off the part
                               _row("mug_0003#1", True, start, theta, sad=None)])
  b = _search(tmp_path / "b", [_row("mug_0000#1", True, start + 10, theta),
                               _row("kettle_0000#2", True, start, theta)])
  grips = hp.found_grips([a, b])
  # the unfound row and the lifts off the part are left out
  assert sorted(grips) == ["kettle_0000#2", "mug_0000#1"]
  assert sorted(hp.found_grips([a], max_sad_cm=5.0)) == ["mug_0000#1", "mug_0002#1"]
  # the search's own offsets: moved, and turned in the start's palm frame
  want = hp.grasp_search.turned_pose(start, np.array(theta))
  np.testing.assert_allclose(grips["mug_0000#1"]["h"], want, atol=1e-6)
  np.testing.assert_allclose(want[:3], start[:3] + theta[:3])
  assert np.abs(want[3:6] - start[3:6]).max() > 0.05
  np.testing.assert_allclose(grips["mug_0000#1"]["h"][6:], start[6:])
  assert grips["mug_0000#1"]["search"] == str(a)  # the first folder wins
  with pytest.raises(ValueError, match="not a --start hook"):
    hp.found_grips([_search(tmp_path / "c", [], start="pseudo")])
  with pytest.raises(ValueError, match="search it again"):  # offsets on the angles then
    hp.found_grips([_search(tmp_path / "e", [], settings={"start": "hook"})])
  with pytest.raises(ValueError, match="scaled copy"):
    hp.found_grips([_search(tmp_path / "d", [_row("mug_0000#1@x1.25", True, start, theta)])])


def test_replace_poses_changes_only_the_found_rows():
  poses = _poses()
  grip = np.linspace(0, 1, 8)
  out, missing = hp.replace_poses(poses, ["a#0", "b#1", "c#0"],
                                  {"b#1": {"h": grip}, "zz#0": {"h": grip}})
  assert missing == ["zz#0"]
  np.testing.assert_allclose(out["h"][1], grip, atol=1e-7)
  np.testing.assert_allclose(out["wrist_pos"][1], grip[:3], atol=1e-7)
  np.testing.assert_allclose(out["wrist_rot"][1], grip[3:6], atol=1e-7)
  np.testing.assert_allclose(out["theta"][1], grip[6:], atol=1e-7)
  for k in poses:
    np.testing.assert_array_equal(np.delete(out[k], 1, axis=0), np.delete(poses[k], 1, axis=0))
  np.testing.assert_array_equal(out["h0"][1], poses["h0"][1])  # the IK's start is kept
  assert out["hook"].tolist() == [False, True, False]
  assert out["h"].dtype == np.float32
  np.testing.assert_array_equal(poses["h"], _poses()["h"])  # the input is not changed
  with pytest.raises(ValueError, match="another hand"):
    hp.replace_poses(poses, ["a#0"], {"a#0": {"h": np.zeros(5)}})


def test_main_writes_the_copy_and_refuses_foreign_rows(tmp_path, monkeypatch, capsys):
  run = tmp_path / "run"
  ik = run / "ik" / "shadow"
  ik.mkdir(parents=True)
  poses = _poses()
  np.savez(ik / "pseudo_poses.npz", **poses)
  (ik / "manifest.json").write_text("{}")
  monkeypatch.setattr(hp, "map_row_names", lambda run_dir: ["a#0", "b#1", "c#0"])
  grip = np.full(8, 0.25)
  search = _search(tmp_path / "s", [_row("c#0", True, grip, [0.0] * 8)])
  out = tmp_path / "out"
  assert hp.main([str(run), str(search), str(out)]) == 0
  with np.load(out / "pseudo_poses.npz") as z:
    np.testing.assert_allclose(z["h"][2], grip, atol=1e-6)
    np.testing.assert_array_equal(z["h"][:2], poses["h"][:2])
    assert z["hook"].tolist() == [False, False, True]
  assert json.loads((out / "hook_pseudo_poses.json").read_text())["rows"] == {"c#0": str(search)}
  assert (out / "manifest.json").exists()
  foreign = _search(tmp_path / "f", [_row("zz#0", True, grip, [0.0] * 8)])
  assert hp.main([str(run), str(foreign), str(tmp_path / "out2")]) == 2
  assert "not rows of" in capsys.readouterr().err
  assert not (tmp_path / "out2").exists()
  with pytest.raises(SystemExit):
    hp.parse_args([str(run), str(search), str(ik)])  # never over the run's own poses
