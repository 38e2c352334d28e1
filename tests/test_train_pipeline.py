"""Config presets/overrides, pipeline stage caching (fake stages), the CLI."""

import subprocess
import sys

import numpy as np
import pytest

from second_grasp_jax import io
from second_grasp_jax.train import config, pipeline


def test_presets_are_valid_and_differ_where_they_should():
  smoke, gpu = config.default_config("cpu-smoke"), config.default_config("gpu")
  for cfg in (smoke, gpu):
    config.validate(cfg)
    assert cfg.network.policy_obs_key == "state"
    assert cfg.network.value_obs_key == "privileged_state"
  assert gpu.ppo.num_envs >= 8192 > smoke.ppo.num_envs
  assert 16 <= gpu.ppo.unroll_length <= 40
  assert gpu.ppo.num_timesteps > 1000 * smoke.ppo.num_timesteps
  with pytest.raises(ValueError, match="preset"):
    config.default_config("tpu")


def test_overrides_apply_and_bad_values_name_the_key():
  cfg = config.load("cpu-smoke", ["ppo.num_envs=32", "ppo.batch_size=32",
                                  "guidance.contact_points=valid_raw"])
  assert cfg.ppo.num_envs == 32 and cfg.guidance.contact_points == "valid_raw"
  with pytest.raises(ValueError, match="ppo.num_env"):
    config.load("cpu-smoke", ["ppo.num_env=3"])
  with pytest.raises(ValueError, match="num_minibatches"):
    config.load("cpu-smoke", ["ppo.num_envs=24"])
  with pytest.raises(ValueError, match="contact_points"):
    config.load("cpu-smoke", ["guidance.contact_points=all"])


def test_a_saved_config_json_loads_back(tmp_path):
  cfg = config.load("gpu", ["seed=7"])
  from second_grasp_jax import config as cfglib
  io.write_text(tmp_path / "c.json", cfglib.to_json(cfg))
  again = config.load(str(tmp_path / "c.json"), ["ppo.learning_rate=1e-4"])
  assert again.seed == 7 and again.ppo.learning_rate == 1e-4
  assert again.ppo.num_envs == cfg.ppo.num_envs
  # A config saved before a key existed gets the preset's default for it.
  old = cfg.to_dict()
  del old["eval"]["lift_threshold"]
  old["ablate"]["variants"] = {"only": ()}
  io.write_json(tmp_path / "old.json", old)
  again = config.load(str(tmp_path / "old.json"), ["eval.object_scale=0.5"])
  assert again.eval.lift_threshold == 0.05 and again.eval.object_scale == 0.5
  assert again.seed == 7 and list(again.ablate.variants) == ["only"]


class FakeStages:
  """Fast stand-ins that count their calls and write a file each."""

  def __init__(self):
    self.calls = []

  def __getitem__(self, stage):
    def fn(ctx):
      self.calls.append(stage)
      io.write_json(ctx.dirs[stage] / "out.json", {"stage": stage})
    return fn

  def fns(self):
    return {s: self[s] for s in pipeline.STAGES}


def test_unchanged_stages_are_skipped_and_changes_rerun_downstream(tmp_path):
  cfg = config.default_config("cpu-smoke")
  fake = FakeStages()
  status = pipeline.run(cfg, tmp_path, stage_fns=fake.fns(), log=lambda m: None)
  assert fake.calls == list(pipeline.STAGES)
  assert set(status.values()) == {"ran"}
  assert (tmp_path / "ik" / cfg.hand / "stamp.json").exists()

  fake.calls.clear()
  status = pipeline.run(cfg, tmp_path, stage_fns=fake.fns(), log=lambda m: None)
  assert fake.calls == [] and set(status.values()) == {"cached"}

  # An eval-only change reruns eval only; a PPO change reruns train and eval.
  cfg2 = config.load("cpu-smoke", ["eval.num_videos=0"])
  pipeline.run(cfg2, tmp_path, stage_fns=fake.fns(), log=lambda m: None)
  assert fake.calls == ["eval"]
  fake.calls.clear()
  cfg3 = config.load("cpu-smoke", ["eval.num_videos=0", "ppo.learning_rate=1e-3"])
  pipeline.run(cfg3, tmp_path, stage_fns=fake.fns(), log=lambda m: None)
  assert fake.calls == ["train", "eval"]
  fake.calls.clear()
  # A contact-map choice reruns contact and everything after it.
  cfg4 = config.load("cpu-smoke", ["eval.num_videos=0", "ppo.learning_rate=1e-3",
                                   "guidance.contact_points=valid_semantic"])
  pipeline.run(cfg4, tmp_path, stage_fns=fake.fns(), log=lambda m: None)
  assert fake.calls == ["contact", "ik", "train", "eval"]


def test_until_stops_and_interrupted_stage_reruns(tmp_path):
  cfg = config.default_config("cpu-smoke")
  fake = FakeStages()
  pipeline.run(cfg, tmp_path, until="contact", stage_fns=fake.fns(), log=lambda m: None)
  assert fake.calls == ["objects", "render", "contact"]

  def crash(ctx):
    raise KeyboardInterrupt
  with pytest.raises(KeyboardInterrupt):
    pipeline.run(cfg, tmp_path, stage_fns={**fake.fns(), "ik": crash},
                 log=lambda m: None)
  assert not (tmp_path / "ik" / cfg.hand / "stamp.json").exists()
  fake.calls.clear()
  pipeline.run(cfg, tmp_path, stage_fns=fake.fns(), log=lambda m: None)
  assert fake.calls == ["ik", "train", "eval"]
  with pytest.raises(ValueError, match="until"):
    pipeline.run(cfg, tmp_path, until="nope", stage_fns=fake.fns())


def test_variant_runs_reuse_matching_stage_folders(tmp_path):
  cfg = config.default_config("cpu-smoke")
  fake = FakeStages()
  pipeline.run(cfg, tmp_path / "main", stage_fns=fake.fns(), log=lambda m: None)
  fake.calls.clear()
  variant = config.load("cpu-smoke", ["guidance.contact_reward=False"])
  status = pipeline.run(variant, tmp_path / "v", stage_fns=fake.fns(),
                        reuse_from=[tmp_path / "main"], log=lambda m: None)
  assert status["objects"] == status["render"] == status["ik"] == "reused"
  assert fake.calls == ["train", "eval"]


def test_imported_mesh_folder_enters_the_fingerprint(tmp_path):
  (tmp_path / "m").mkdir()
  (tmp_path / "m" / "a.obj").write_text("v 0 0 0\n")
  cfg = config.load("cpu-smoke", [f"objects.import_dir={tmp_path / 'm'}"])
  fp1 = pipeline.fingerprints(cfg)["objects"]
  (tmp_path / "m" / "a.obj").write_text("v 0 0 1\n")
  assert pipeline.fingerprints(cfg)["objects"] != fp1


def test_imported_meshes_train_unless_a_split_is_named(tmp_path):
  (tmp_path / "m").mkdir()
  (tmp_path / "m" / "a.obj").write_text("v 0 0 0\n")
  user = config.load("cpu-smoke", [f"objects.import_dir={str(tmp_path / 'm')!r}"])
  assert pipeline.import_split(user) == "train"  # `make train OBJECTS=DIR`
  named = config.load("cpu-smoke", [f"objects.import_dir={str(tmp_path / 'm')!r}",
                                    "objects.import_split=test_unseen"])
  assert pipeline.import_split(named) == "test_unseen"
  assert (pipeline.fingerprints(user, "objects") !=
          pipeline.fingerprints(named, "objects"))
  # procedural objects ignore the split: the fingerprint stays what it was
  assert (pipeline.fingerprints(config.load("cpu-smoke"), "objects") ==
          pipeline.fingerprints(config.load(
              "cpu-smoke", ["objects.import_split=test_unseen"]), "objects"))


@pytest.mark.parametrize("key,value,passed", [
    ("collision_split_min_gain", 0.05,
     {"collision.split_min_gain": 0.05, "collision.handle_arcs": 0}),
    ("collision_handle_arcs", 4,
     {"collision.split_min_gain": 0.0, "collision.handle_arcs": 4})])
def test_collision_options_enter_the_objects_fingerprint_only_when_on(
    monkeypatch, tmp_path, key, value, passed):
  off = config.load("cpu-smoke")
  on = config.load("cpu-smoke", [f"objects.{key}={value}"])
  assert key not in pipeline.stage_inputs("objects", off)
  assert pipeline.fingerprints(on)["objects"] != pipeline.fingerprints(off)["objects"]
  # The setting reaches the objects stage's own config.
  assert _objects_stage_overrides(monkeypatch, tmp_path, on, "make_dataset") == passed


def _objects_stage_overrides(monkeypatch, tmp_path, cfg, maker: str) -> dict:
  """The config_overrides the objects stage passes to `objects.<maker>`."""
  from second_grasp_jax import objects
  seen = {}
  monkeypatch.setattr(objects, maker,
                      lambda *a, config_overrides=None, **k: seen.update(config_overrides))
  ctx = pipeline.Context(cfg=cfg, run_dir=tmp_path, dirs={"objects": tmp_path / "objects"},
                         fingerprints={})
  pipeline._objects(ctx)  # pylint: disable=protected-access
  return seen


def test_tip_offset_enters_the_ik_fingerprint_only_when_on():
  off = config.load("cpu-smoke")
  on = config.load("cpu-smoke", ["ik.tip_offset=0.005"])
  assert "tip_offset" not in pipeline.stage_inputs("ik", off)["ik"]
  # the IK stage's own manifest fingerprint (second-grasp ik) sees the same
  from second_grasp_jax.ik import pipeline as ik_pipeline
  assert "tip_offset" not in ik_pipeline.fingerprint_config(off.ik)
  assert ik_pipeline.fingerprint_config(on.ik)["tip_offset"] == 0.005
  assert pipeline.fingerprints(on)["objects"] == pipeline.fingerprints(off)["objects"]
  assert pipeline.fingerprints(on)["ik"] != pipeline.fingerprints(off)["ik"]


def test_native_import_size_reaches_the_importer_and_the_fingerprint(monkeypatch, tmp_path):
  off = config.load("cpu-smoke", [f"objects.import_dir={str(tmp_path)!r}"])
  on = config.load("cpu-smoke", [f"objects.import_dir={str(tmp_path)!r}",
                                 "objects.import_scale_extent=native"])
  assert "import_scale_extent" not in pipeline.stage_inputs("objects", off)
  assert pipeline.fingerprints(on)["objects"] != pipeline.fingerprints(off)["objects"]
  seen = _objects_stage_overrides(monkeypatch, tmp_path, on, "import_meshes")
  assert seen["imports.scale_extent"] == "native"


def test_init_checkpoint_enters_the_train_fingerprint_by_content(tmp_path):
  ckpts = tmp_path / "checkpoints"
  ckpts.mkdir()
  (ckpts / "step_000000000008.json").write_text("{}")
  (ckpts / "step_000000000008.npz").write_bytes(b"first")
  off = config.load("cpu-smoke")
  on = config.load("cpu-smoke", [f"train.init_from={str(tmp_path)!r}"])
  assert "init_from" not in pipeline.stage_inputs("train", off)["train"]
  first = pipeline.fingerprints(on)
  assert first["ik"] == pipeline.fingerprints(off)["ik"]
  assert first["train"] != pipeline.fingerprints(off)["train"]
  (ckpts / "step_000000000008.npz").write_bytes(b"other")  # same path, new weights
  assert pipeline.fingerprints(on)["train"] != first["train"]
  missing = config.load("cpu-smoke", [f"train.init_from={str(tmp_path / 'none')!r}"])
  with pytest.raises(FileNotFoundError, match="none"):
    pipeline.fingerprints(missing)


def test_an_exported_policy_json_loads_the_config_it_was_trained_with(tmp_path):
  trained = config.load("gpu", ["ppo.episode_length=77"])
  io.write_json(tmp_path / "policy.json", {"format": "second-grasp-policy/1",
                                           "obs_size": 3, "config": trained.to_dict()})
  cfg = config.load(str(tmp_path / "policy.json"), ["eval.episodes_per_object=1"])
  assert cfg.ppo.episode_length == 77 and cfg.name == "gpu"
  assert tuple(cfg.env.overrides) == tuple(trained.env.overrides)
  assert cfg.eval.episodes_per_object == 1


def test_a_policy_trained_from_a_checkpoint_elsewhere_evaluates_on_user_meshes(tmp_path):
  """An exported policy's config names its run's start (`train.init_from`) as a
  path on the training machine; evaluating user meshes (the stages up to ik)
  must not need that file."""
  trained = config.load("gpu", ["train.init_from=/elsewhere/runs/gpu_split_ft/init"])
  io.write_json(tmp_path / "policy.json", {"format": "second-grasp-policy/1",
                                           "obs_size": 3, "config": trained.to_dict()})
  cfg = config.load(str(tmp_path / "policy.json"))
  with pytest.raises(FileNotFoundError, match="gpu_split_ft"):
    pipeline.fingerprints(cfg)
  meshes = tmp_path / "meshes"
  meshes.mkdir()
  (meshes / "a.obj").write_text("v 0 0 0\n")
  from second_grasp_jax import config as cfglib
  user = cfglib.apply_overrides(cfg, {"objects.import_dir": str(meshes)})
  upto_ik = pipeline.fingerprints(user, until="ik")
  assert list(upto_ik) == list(pipeline.STAGES[:pipeline.STAGES.index("ik") + 1])
  assert list(pipeline.fingerprints(user, until="objects")) == ["objects"]
  # the stages it does compute are the full chain's
  full = pipeline.fingerprints(cfglib.apply_overrides(user, {"train.init_from": ""}))
  assert all(full[s] == fp for s, fp in upto_ik.items())


def test_user_meshes_without_a_category_are_reported_by_name(monkeypatch, tmp_path):
  import types
  from second_grasp_jax import objects
  from second_grasp_jax.train import envio
  records = [types.SimpleNamespace(id=i, category=c) for i, c in (
      ("carton", "unknown"), ("core-mug-1", "mug"), ("rod", "unknown"))]
  monkeypatch.setattr(objects, "load_manifest",
                      lambda _: types.SimpleNamespace(objects=records))
  names = envio.index_names({"objects": tmp_path, "contact": tmp_path})
  assert names["categories"] == {0: "carton", 1: "mug", 2: "rod"}
  assert names["ids"] == {0: "carton", 1: "core-mug-1", 2: "rod"}


def test_the_env_follows_the_hand_unless_named():
  from second_grasp_jax.train import envio
  assert envio.env_name(config.load("cpu-smoke")) == "ShadowLift"
  assert envio.env_name(config.load("cpu-smoke", ["hand=allegro"])) == "AllegroLift"
  assert envio.env_name(config.load("cpu-smoke", ["hand=leap"])) == "LeapLift"
  with pytest.raises(ValueError, match="not the env of hand=allegro"):
    envio.env_name(config.load("cpu-smoke", ["hand=allegro", "env.name=ShadowLift"]))
  # "" and the hand's own env name are one train stage (older runs named it)
  named = config.load("cpu-smoke", ["env.name=ShadowLift"])
  assert pipeline.fingerprints(named)["train"] == pipeline.fingerprints(
      config.load("cpu-smoke"))["train"]


def test_a_bad_env_override_or_hand_fails_before_any_stage_runs(tmp_path, capsys):
  fake = FakeStages()
  for bad, match in ((['env.overrides=("reward.nosuch=1",)'], "reward.nosuch"),
                     (['env.overrides=("impl=cuda",)'], "impl"),
                     (["hand=robotiq"], "robotiq"),
                     (["eval.success_radius=0.0"], "success.radius")):
    with pytest.raises(pipeline.ConfigError, match=match):
      pipeline.run(config.load("cpu-smoke", bad), tmp_path, stage_fns=fake.fns(),
                   log=lambda m: None)
    assert fake.calls == []
  # what the stage itself would override is not held against the config: the
  # ablation switch turns the intent gate off
  pipeline.check_config(config.load("cpu-smoke", [
      'env.overrides=("reward.intent_gate=2.0",)', "guidance.contact_reward=False"]))
  # a run that stops before training does not need the env
  pipeline.run(config.load("cpu-smoke", ['env.overrides=("reward.nosuch=1",)']),
               tmp_path, until="ik", stage_fns=fake.fns(), log=lambda m: None)
  assert fake.calls == ["objects", "render", "contact", "ik"]
  from second_grasp_jax import cli
  assert cli.main(["pipeline", "--run-dir", str(tmp_path / "cli"),
                   "--set", 'env.overrides=("reward.nosuch=1",)']) == 2
  assert "error: env config (env.overrides, hand, ppo, eval): " in capsys.readouterr().err
  assert not (tmp_path / "cli").exists()


def test_a_policy_for_a_hand_the_run_has_no_poses_for_says_how_to_make_them(
    tmp_path, capsys):
  from second_grasp_jax.train import evaluate_cli
  policy = tmp_path / "allegro_policy"
  policy.mkdir()
  io.write_json(policy / "policy.json", {
      "format": "second-grasp-policy/1", "obs_size": 3,
      "config": config.load("cpu-smoke", ["hand=allegro"]).to_dict()})
  run = tmp_path / "run"
  (run / "ik" / "shadow").mkdir(parents=True)
  assert evaluate_cli.run("cpu-smoke", str(run), policy=str(policy)) == 1
  out = capsys.readouterr().out
  assert "hand=allegro" in out and f"--maps {run / 'contact'} --hand allegro" in out


def test_a_warp_policy_evaluates_under_c_on_the_cpu_only():
  from second_grasp_jax.train import evaluate_cli
  cfg = config.load("gpu")
  assert "impl=warp" in cfg.env.overrides
  on_cpu = evaluate_cli.cpu_impl_overrides(cfg, "cpu")
  assert "impl=warp" not in on_cpu and "impl=c" in on_cpu
  assert [o for o in on_cpu if o != "impl=c"] == [
      o for o in cfg.env.overrides if o != "impl=warp"]  # the rest kept, in order
  assert evaluate_cli.cpu_impl_overrides(cfg, "gpu") == tuple(cfg.env.overrides)


def test_eval_with_a_missing_policy_folder_says_so(tmp_path, capsys):
  from second_grasp_jax.train import evaluate_cli
  assert evaluate_cli.run("cpu-smoke", str(tmp_path), policy=str(tmp_path / "nope")) == 1
  assert "nope" in capsys.readouterr().out


def test_select_contact_points_swaps_the_point_set(tmp_path):
  path = tmp_path / "contact_maps.npz"
  valid = np.array([[1, 0, 0]], bool)
  sem = np.array([[1, 1, 0]], bool)
  io.write_npz(path, valid=valid, valid_semantic=sem, valid_raw=np.ones((1, 3), bool),
               scores=np.ones((1, 3), np.float32),
               scores_semantic=np.full((1, 3), 0.5, np.float32),
               scores_raw=np.full((1, 3), 0.2, np.float32))
  pipeline.select_contact_points(path, "valid_semantic")
  z = io.read_npz(path)
  np.testing.assert_array_equal(z["valid"], sem)
  np.testing.assert_array_equal(z["valid_sgcr"], valid)
  np.testing.assert_allclose(z["scores"], [[0.5, 0.5, 0.0]])


def test_cli_lists_the_stage_six_commands():
  out = subprocess.run([sys.executable, "-m", "second_grasp_jax.cli", "--help"],
                       capture_output=True, text=True, check=True).stdout
  for cmd in ("pipeline", "train", "eval", "ablate"):
    assert cmd in out
  out = subprocess.run([sys.executable, "-m", "second_grasp_jax.cli", "pipeline",
                        "--help"], capture_output=True, text=True, check=True).stdout
  assert "--until" in out and "--resume" in out and "--set" in out


def test_ablation_runs_each_variant_and_writes_the_table(tmp_path):
  from second_grasp_jax.train import ablate

  def fake_eval(ctx):
    gsr = 0.5 + 0.1 * ctx.cfg.guidance.pose_reward + 0.2 * ctx.cfg.guidance.contact_reward
    split = {"overall": {"gsr": {"value": gsr}, "sd": {"value": 1.0}}}
    io.write_json(ctx.dirs["eval"] / "eval.json",
                  {"splits": {"test_seen": split, "test_unseen": split}})

  fake = FakeStages()
  cfg = config.default_config("cpu-smoke")
  md = ablate.run(cfg, tmp_path, stage_fns={**fake.fns(), "eval": fake_eval})
  lines = [l for l in md.splitlines() if l.startswith("| ")][1:]
  assert [l.split("|")[1].strip() for l in lines] == list(cfg.ablate.order)
  assert "| task_only | ✗ | ✗ | ✗ | 50.00 |" in md
  assert "| sgcr | ✓ | ✓ | ✓ | 80.00 |" in md
  assert (tmp_path / "eval" / "ablation.md").exists()
  # Objects and renders are computed once and shared by every variant.
  assert fake.calls.count("objects") == 1 and fake.calls.count("render") == 1
  with pytest.raises(ValueError, match="variant"):
    ablate.variant_config(cfg, "nope")


def test_report_reads_a_run_and_writes_the_results_schema(tmp_path):
  import json
  from second_grasp_jax.train import report
  run = tmp_path / "run"
  (run / "train").mkdir(parents=True)
  recs = [{"step": 100 * i, "time_s": 60.0 * i, "training/sps": 1000.0 + i,
           "episode/success_rate": r} for i, r in enumerate([0.1, 0.5, 0.92, 0.97])]
  (run / "train" / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
  io.write_json(run / "train" / "policy" / "policy.json",
                {"device": "H100", "num_devices": 1, "num_steps": 300, "config": {"name": "gpu"}})
  split = lambda g: {"overall": {"episodes": 10, **{k: {"value": v} for k, v in (
      ("gsr", g), ("gsr_latched", g), ("msad_cm", 2.5), ("isr", 0.8), ("sd", 1.5))}}}
  io.write_json(run / "eval" / "eval.json", {"splits": {
      "train": split(0.99), "test_seen": split(0.95), "test_unseen": split(0.9)}})
  out_json = tmp_path / "train.json"
  io.write_json(out_json, {"bench": {"rows": [], "device": "cpu"}, "stale": 1})
  got = report.write(run, out_json, tmp_path / "train.md")
  assert got["gpu"] == "H100"
  assert got["minutes_to_gsr90"] == 2.0 and got["minutes_to_gsr95"] == 3.0
  assert got["env_steps_per_s"] == 1002.0  # median without the compile epoch
  assert got["final"]["train"]["gsr"] == 0.99
  assert got["final"]["seen"]["msad_cm"] == 2.5 and got["final"]["unseen"]["gsr"] == 0.9
  saved = io.read_json(out_json)
  assert "bench" in saved and "stale" not in saved
  assert "| test_seen | 95.0 |" in (tmp_path / "train.md").read_text()
  # republished onto a page with hand-written sections: those stay, the
  # generated head and the generated section are replaced
  page = tmp_path / "page.md"
  page.write_text("# Training\n\nold head | test_seen | 1.0 |\n\n## Evidence\n\nkept text\n"
                  "\n## PPO throughput (train/bench.py)\n\nold bench\n\n## Later\n\nalso kept\n")
  report.write(run, out_json, page)
  text = page.read_text()
  assert "| test_seen | 95.0 |" in text and "old head" not in text
  assert "kept text" in text and "also kept" in text and "old bench" not in text
  assert text.index("## Evidence") < text.index("## PPO throughput") < text.index("## Later")
  assert text.count("## PPO throughput") == 1


def test_merge_markdown_appends_new_generated_sections():
  from second_grasp_jax.train import report
  merged = report.merge_markdown("# T\n\nnew\n\n## Ablation\n\ntable\n",
                                 "# T\n\nold\n\n## Notes\n\nmine\n")
  assert merged == "# T\n\nnew\n\n## Notes\n\nmine\n## Ablation\n\ntable\n"
  assert report.merge_markdown("# T\n", "") == "# T\n"


def test_time_budget_reruns_training_but_keeps_its_checkpoints():
  short = config.load("cpu-smoke", ["train.max_minutes=5"])
  longer = config.load("cpu-smoke", ["train.max_minutes=20"])
  other = config.load("cpu-smoke", ["train.max_minutes=5", "ppo.num_envs=16"])
  fp_s, fp_l = pipeline.fingerprints(short), pipeline.fingerprints(longer)
  assert fp_s["ik"] == fp_l["ik"] and fp_s["train"] != fp_l["train"]
  assert fp_s["eval"] != fp_l["eval"]
  ck = lambda c: pipeline.checkpoint_fingerprint(c, pipeline.fingerprints(c)["ik"])
  assert ck(short) == ck(longer) != ck(other)


def test_gpu_env_overrides_are_env_keys_and_eval_switches_randomisation_off(
    monkeypatch, tmp_path):
  from second_grasp_jax import envs
  from second_grasp_jax.train import envio
  cfg = config.load("gpu")
  dirs = {k: tmp_path / k for k in ("objects", "contact", "ik")}
  over = envio.env_overrides(cfg, dirs)
  assert over["randomize.object_scales"] == (0.8, 1.0, 1.25, 1.5)
  assert over["randomize.pseudo_pose_reset"] == 0.5
  assert over["reward.intent"] == 2.0 and over["observation.region_in_world"]
  # the ablation switches win over the preset's env.overrides
  task_only = envio.env_overrides(config.load(
      "gpu", ["guidance.pose_reward=False", "guidance.contact_reward=False"]), dirs)
  assert task_only["randomize.pseudo_pose_reset"] == 0.0
  assert (task_only["reward.intent"] == task_only["reward.contact"]
          == task_only["reward.intent_gate"] == 0.0)
  assert task_only["reward.pose"] == 0.0
  pose_only = envio.env_overrides(config.load(
      "gpu", ["guidance.contact_reward=False"]), dirs)
  assert pose_only["randomize.pseudo_pose_reset"] == 0.5
  assert pose_only["reward.intent"] == 0.0
  from second_grasp_jax import config as cfglib
  from second_grasp_jax.envs import lift
  lift.validate_config(cfglib.apply_overrides(envs.default_config("ShadowLift"),
                                              over))  # every key exists, valid
  seen = {}
  monkeypatch.setattr(envs, "load", lambda name, config_overrides: seen.update(
      config_overrides) or "env")
  monkeypatch.setattr(envio, "object_splits", lambda _: [])
  envio.eval_env(cfg, dirs)
  assert seen["randomize.mass_scale"] == (1.0, 1.0)
  assert seen["randomize.object_scales"] == (1.0,)
  assert seen["randomize.pseudo_pose_reset"] == 0.0
  assert seen["randomize.part_weights"] == ()
  assert seen["impl"] == "warp"
  # a training run's own pseudo-pose folder is for training only: evaluation
  # reads the rows of the run it evaluates on
  hook = config.load("gpu", ["env.overrides=('data.pseudo_pose_dir=/elsewhere/ik_hook',)"])
  assert envio.env_overrides(hook, dirs)["data.pseudo_pose_dir"] == "/elsewhere/ik_hook"
  envio.eval_env(hook, dirs)
  assert seen["data.pseudo_pose_dir"] == str(dirs["ik"])
  assert seen["data.objects_dir"] == str(dirs["objects"])


def test_eval_diagnosis_keys_set_size_mass_and_categories(monkeypatch, tmp_path):
  import types
  from second_grasp_jax import envs, objects
  from second_grasp_jax.train import envio
  cfg = config.load("cpu-smoke", ["eval.object_scale=0.6", "eval.mass_scale=0.5",
                                  "eval.categories=('kettle',)", "eval.max_extent=0.15"])
  dirs = {k: tmp_path / k for k in ("objects", "contact", "ik")}
  seen = {}
  bank = types.SimpleNamespace(object_index=np.array([0, 1, 1, 2]))
  monkeypatch.setattr(envs, "load", lambda name, config_overrides: seen.update(
      config_overrides) or types.SimpleNamespace(bank=bank))
  monkeypatch.setattr(envio, "object_splits", lambda _: ["test_unseen"] * 3)
  cats = ["mug", "kettle", "kettle"]
  monkeypatch.setattr(objects, "load_manifest", lambda _: types.SimpleNamespace(
      objects=[types.SimpleNamespace(category=c) for c in cats]))
  env, rows = envio.eval_env(cfg, dirs)("test_unseen")
  assert seen["randomize.mass_scale"] == (0.5, 0.5)
  assert seen["randomize.object_scales"] == (0.6,)
  assert seen["data.max_extent"] == 0.15 and seen["randomize.max_scaled_extent"] == 0
  np.testing.assert_array_equal(rows, [1, 2, 3])  # object 0 (the mug) left out
  assert seen["data.fit_extent"] == 0.0
  with pytest.raises(ValueError, match="eval.max_extent"):
    config.load("cpu-smoke", ["eval.max_extent=-0.1"])
  with pytest.raises(ValueError, match="eval.fit_extent"):
    config.load("cpu-smoke", ["eval.fit_extent=0.1", "eval.max_extent=0.15"])
  assert envio.eval_overrides(config.load(
      "cpu-smoke", ["eval.fit_extent=0.08"]))["data.fit_extent"] == 0.08
  bad = config.load("cpu-smoke", ["eval.categories=('teapot',)"])
  with pytest.raises(ValueError, match="teapot"):
    envio.eval_env(bad, dirs)


def test_a_gpu_sized_preset_on_the_cpu_warns():
  gpu, smoke = config.load("gpu"), config.load("cpu-smoke")
  warning = pipeline._gpu_preset_on_cpu_warning(gpu, "cpu")  # pylint: disable=protected-access
  assert warning and "8192 envs (config gpu)" in warning and "docs/gpu.md" in warning
  assert pipeline._gpu_preset_on_cpu_warning(gpu, "gpu") is None  # pylint: disable=protected-access
  assert pipeline._gpu_preset_on_cpu_warning(smoke, "cpu") is None  # pylint: disable=protected-access
