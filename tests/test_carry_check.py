"""scripts/carry_check.py: what a lent-GPU call carries, against its limit."""
import importlib.util
import pathlib
import subprocess

import pytest

_PATH = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "carry_check.py"
_spec = importlib.util.spec_from_file_location("carry_check", _PATH)
carry_check = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(carry_check)


@pytest.fixture
def repo(tmp_path):
  """A git repo: 1,000 tracked bytes, 300 untracked ones git does not ignore,
  a staged file since deleted, and an ignored 5,000-byte carry folder."""
  subprocess.run(["git", "init", "-q"], cwd=tmp_path, check=True)
  (tmp_path / ".gitignore").write_text(".wc1/\n")
  (tmp_path / "tracked.bin").write_bytes(b"t" * 1000)
  (tmp_path / "gone.bin").write_bytes(b"g" * 700)
  subprocess.run(["git", "add", "tracked.bin", ".gitignore", "gone.bin"],
                 cwd=tmp_path, check=True)
  (tmp_path / "gone.bin").unlink()
  (tmp_path / "notes.txt").write_bytes(b"n" * 300)
  (tmp_path / ".wc1").mkdir()
  (tmp_path / ".wc1" / "warp.part.aa").write_bytes(b"w" * 5000)
  return tmp_path


def test_tree_counts_tracked_and_unignored_files_only(repo):
  names = sorted(p.name for p in carry_check.tree_files(repo))
  assert names == [".gitignore", "notes.txt", "tracked.bin"]
  tree, rows = carry_check.check(repo, [".wc1", "runs/none"], limit=7000)
  assert tree == 1000 + 300 + len(".wc1/\n")
  wc1, none = rows
  assert wc1 == {"carry": ".wc1", "bytes": 5000, "total": tree + 5000, "fits": True}
  assert none["bytes"] is None and not none["fits"]
  assert carry_check.folder_bytes(repo / ".wc1" / "warp.part.aa") == 5000


def test_a_call_over_the_limit_fails(repo, monkeypatch, capsys):
  assert carry_check.main(["--root", str(repo), "--only", ".wc1"]) == 0
  monkeypatch.setattr(carry_check, "LIMIT_BYTES", 6000)
  assert carry_check.main(["--root", str(repo), "--only", ".wc1"]) == 1
  assert "OVER" in capsys.readouterr().out
  assert carry_check.main(["--root", str(repo), "--only", "runs/none"]) == 2
