"""`second-grasp render | contact | show-contacts` (stage 2 and 3 commands).

Only argparse is imported here; the stages are imported inside the commands so
`second-grasp --help` stays instant.
"""

from __future__ import annotations

import argparse


def _add_set(p: argparse.ArgumentParser) -> None:
  p.add_argument("--set", dest="overrides", action="append", default=[],
                 metavar="KEY=VALUE",
                 help="config override by dotted key (repeatable), e.g. "
                 "--set width=128")


def _render(args: argparse.Namespace) -> int:
  from second_grasp_jax import config as config_lib
  from second_grasp_jax.contact import render
  cfg = config_lib.apply_overrides(render.default_config(), args.overrides)
  path = render.render_dataset(args.objects, args.out, cfg, object_ids=args.only)
  from second_grasp_jax import io
  manifest = io.read_json(path)
  print(f"rendered {len(manifest['rendered'])} object(s), skipped "
        f"{len(manifest['skipped'])}; manifest: {path}")
  return 0 if manifest["rendered"] or not manifest["skipped"] else 1


def _contact(args: argparse.Namespace) -> int:
  from second_grasp_jax import config as config_lib
  from second_grasp_jax.contact import maps  # the SGCR helper's module
  cfg = config_lib.apply_overrides(maps.default_config(), args.overrides)
  out = maps.build_contact_maps(args.objects, args.renders, args.out, cfg)
  print(f"contact maps: {out}")
  return 0


def _show(args: argparse.Namespace) -> int:
  from second_grasp_jax import config as config_lib
  from second_grasp_jax.contact import show
  cfg = config_lib.apply_overrides(show.default_config(), args.overrides)
  written = show.show_contacts(args.objects, args.maps, args.out, cfg,
                               renders_dir=args.renders)
  print(f"wrote {len(written)} picture(s) to {args.out}")
  return 0 if written else 1


def register(subparsers) -> None:
  """Adds `render`, `contact` and `show-contacts` to the `second-grasp` CLI."""
  p = subparsers.add_parser(
      "render", help="render the four fixed views of every object",
      description="Ray-casts front/back/left/right views of each object: "
      "<out>/<id>/views.npz (rgb, depth, mask, face_index, part_id, K, "
      "world_to_cam, cam_to_world) and PNGs. Resumes: done objects are skipped.")
  p.add_argument("--objects", required=True, help="objects folder (manifest.json)")
  p.add_argument("--out", required=True, help="renders folder to write")
  p.add_argument("--only", nargs="*", default=None, metavar="ID",
                 help="render only these object ids")
  _add_set(p)
  p.set_defaults(func=_render)

  p = subparsers.add_parser(
      "contact", help="part proposals, masks and SGCR contact maps",
      description="Proposes grasp intents per object, segments them in every "
      "view and refines them into 3D contact maps (contact_maps.npz).")
  p.add_argument("--objects", required=True, help="objects folder")
  p.add_argument("--renders", required=True, help="renders folder")
  p.add_argument("--out", required=True, help="contact folder to write")
  _add_set(p)
  p.set_defaults(func=_contact)

  p = subparsers.add_parser(
      "show-contacts", help="pictures of the contact maps (raw vs refined)",
      description="Draws each object's contact maps as heat maps over its "
      "rendered views: raw (per-view proposals) and refined (SGCR) side by side.")
  p.add_argument("--objects", required=True, help="objects folder")
  p.add_argument("--maps", required=True, help="folder with contact_maps.npz")
  p.add_argument("--out", required=True, help="folder for the PNGs")
  p.add_argument("--renders", default=None,
                 help="renders folder (default: <maps>/../renders)")
  _add_set(p)
  p.set_defaults(func=_show)
