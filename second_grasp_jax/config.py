"""The one config system: nested, locked `ml_collections.ConfigDict`s.

Each stage exposes `default_config()`; users override values by dotted keys
(`--set ppo.num_envs=4096` on the CLI, `config_overrides={"ppo.num_envs": 4096}`
from Python). Configs are saved as JSON next to every output they produced.
"""

from __future__ import annotations

import ast
import json
from typing import Any, Iterable, Mapping

from ml_collections import config_dict

ConfigDict = config_dict.ConfigDict


def locked(d: Mapping[str, Any]) -> ConfigDict:
  """Builds a locked ConfigDict (unknown keys raise) from a nested mapping."""
  cfg = config_dict.ConfigDict(dict(d))
  cfg.lock()
  return cfg


def _parse_value(text: str) -> Any:
  if text.lower() in ("true", "false"):  # the spelling of YAML, JSON and shells
    return text.lower() == "true"
  try:
    return ast.literal_eval(text)
  except (ValueError, SyntaxError):
    return text  # a bare string such as `shadow`


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
  """["a.b=1", "c=x"] -> {"a.b": 1, "c": "x"} (values parsed as Python literals).

  Raises:
    ValueError: naming an item that is not of the form key=value.
  """
  pairs = {}
  for item in items:
    if "=" not in item:
      raise ValueError(f"config override {item!r} is not of the form key=value")
    key, value = item.split("=", 1)
    pairs[key.strip()] = _parse_value(value.strip())
  return pairs


def apply_overrides(cfg: ConfigDict,
                    overrides: Mapping[str, Any] | Iterable[str] | None) -> ConfigDict:
  """Returns a copy of `cfg` with dotted-key overrides applied.

  Args:
    cfg: the base config.
    overrides: a mapping {"a.b": value} or strings "a.b=value" (values are parsed
      as Python literals, falling back to strings).

  Raises:
    ValueError: naming the key when it does not exist or the value has the wrong
      type, so a typo in a config never silently does nothing.
  """
  out = ConfigDict(cfg.to_dict())  # deep copy with the same types
  out.lock()
  if not overrides:
    return out
  if not isinstance(overrides, Mapping):
    overrides = parse_overrides(overrides)
  for key, value in overrides.items():
    node = out
    parts = key.split(".")
    for p in parts[:-1]:
      if p not in node or not isinstance(node[p], ConfigDict):
        raise ValueError(f"unknown config key {key!r} (no section {p!r})")
      node = node[p]
    leaf = parts[-1]
    if leaf not in node:
      raise ValueError(f"unknown config key {key!r}; known keys here: "
                       f"{sorted(node.keys())}")
    old = node[leaf]
    if isinstance(old, bool) and not isinstance(value, bool):
      raise ValueError(f"config key {key!r} needs a bool, got {value!r}")
    if isinstance(old, float) and isinstance(value, int) and not isinstance(value, bool):
      value = float(value)
    if isinstance(old, (list, tuple)) and isinstance(value, (list, tuple)):
      value = type(old)(value)
    try:
      node[leaf] = value
    except TypeError as e:
      raise ValueError(f"config key {key!r}: {e}") from None
  return out


def to_json(cfg: ConfigDict) -> str:
  return json.dumps(cfg.to_dict(), indent=2, sort_keys=True, default=str)


def from_dict(d: Mapping[str, Any]) -> ConfigDict:
  return locked(d)
