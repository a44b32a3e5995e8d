"""Inspect a robot: derive the joint-level token layout of an MJCF file, as the server would."""

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import tyro


@dataclass(frozen=True)
class Args:
    action: Annotated[Literal["inspect"], tyro.conf.Positional]
    """What to do: `inspect` an MJCF file."""
    file: Annotated[Path, tyro.conf.Positional]
    """The MJCF XML file."""
    extras_dim: int = 0
    """Size of the task's extras vector (adds one global token when > 0)."""
    json: bool = False
    """Print the whole spec as JSON (without the canonical MJCF text)."""
    dm_control_assets: bool = False
    """Resolve `./common/*.xml` includes from dm_control's shared assets (for the suite's own XMLs)."""


def run(args: Args) -> int:
    from metacontroller.model.embodiment.spec import EmbodimentSpec
    from metacontroller.model.errors import MetaControllerError

    assets = None
    if args.dm_control_assets:
        from dm_control.suite import common

        assets = common.ASSETS
    try:
        spec = EmbodimentSpec.from_mjcf(
            args.file.read_bytes(), name=args.file.stem, extras_dim=args.extras_dim, assets=assets
        )
    except (OSError, MetaControllerError) as e:
        print(f"metacontroller embodiment: {args.file}: {getattr(e, 'message', e)}", file=sys.stderr)
        return 1
    if args.json:
        d = spec.to_dict()
        d.pop("mjcf")
        print(json.dumps(d, indent=1))
        return 0
    print(f"{spec.name}  id={spec.id}  nq={spec.nq} nv={spec.nv} nu={spec.nu} tokens={spec.num_tokens}")
    for i, t in enumerate(spec.tokens):
        flags = ("actuated " if t.actuated else "") + (
            "translation-invariant" if t.translation_invariant else ""
        )
        print(f"  {i:2d} {t.kind:6s} {t.name:24s} axis={t.axis} {flags}")
    return 0
