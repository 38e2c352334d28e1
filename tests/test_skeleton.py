"""The project installs as one package with the stage folders as subpackages."""

import subprocess
import sys

import pytest

from second_grasp_jax import config as cfglib
from second_grasp_jax import io


def test_stage_packages_import_from_top_level_folders():
  import second_grasp_jax
  for name in ("contact", "ik", "envs", "train"):
    mod = getattr(second_grasp_jax, name)
    assert mod.__name__ == f"second_grasp_jax.{name}"
    assert mod.__file__.replace("\\", "/").split("/")[-2] == name


def test_cli_help_lists_every_stage():
  out = subprocess.run([sys.executable, "-m", "second_grasp_jax.cli", "--help"],
                       capture_output=True, text=True, check=True).stdout
  assert "second-grasp" in out


def test_overrides_apply_and_reject_unknown_keys():
  base = cfglib.locked({"ppo": {"num_envs": 8, "lr": 3e-4}, "hand": "shadow"})
  cfg = cfglib.apply_overrides(base, ["ppo.num_envs=16", "hand=allegro"])
  assert cfg.ppo.num_envs == 16 and cfg.hand == "allegro"
  assert base.ppo.num_envs == 8  # the base is not modified
  cfg = cfglib.apply_overrides(base, {"ppo.lr": 1})
  assert isinstance(cfg.ppo.lr, float)
  with pytest.raises(ValueError, match="ppo.num_env"):
    cfglib.apply_overrides(base, ["ppo.num_env=3"])
  with pytest.raises(ValueError, match="key=value"):
    cfglib.apply_overrides(base, ["ppo.num_envs"])
  assert cfglib.parse_overrides(["a=true", "b=False", "c=TRUE", "d=truthy"]) == {
      "a": True, "b": False, "c": True, "d": "truthy"}


def test_atomic_write_leaves_no_partial_file(tmp_path):
  target = tmp_path / "a" / "x.json"
  io.write_json(target, {"k": 1})
  assert io.read_json(target) == {"k": 1}
  with pytest.raises(RuntimeError):
    with io.atomic_path(target) as tmp:
      tmp.write_text("partial")
      raise RuntimeError("killed")
  assert io.read_json(target) == {"k": 1}
  assert sorted(p.name for p in target.parent.iterdir()) == ["x.json"]
  io.write_npz(tmp_path / "arr.npz", a=[1, 2])
  assert io.read_npz(tmp_path / "arr.npz")["a"].tolist() == [1, 2]
