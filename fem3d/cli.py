"""``stimroll fem NAME|FILE [--mesh PRESET] [--out DIR] [--resume] [--start-from RUN_DIR]
[--set ...]``:
run a scene with the 3D reference model (routed here by :mod:`rodmodel.cli`)."""
from __future__ import annotations

import sys
from pathlib import Path

from rodmodel.cli import parse_sets
from rodmodel.scene import SceneError, load_scene, with_updates

__all__ = ["run"]


def run(args) -> int:
    """Run ``args.scene`` (with ``args.set`` overrides, ``args.mesh`` preset)
    into ``args.out`` (default runs/SCENE-fem3d); 0 on success, 2 on a refused
    scene or a failed run (whose part that ran is kept in the run directory)."""
    from rodmodel.output import print_summary

    from .simulate import Fem3dError, check_supported, simulate

    try:
        scene = load_scene(args.scene)
        sets = getattr(args, "set", None)
        if sets:
            scene = with_updates(scene, parse_sets(sets))
        mesh = getattr(args, "mesh", None)
        if mesh:
            scene = with_updates(scene, {"fem3d.mesh": mesh})
        check_supported(scene)
    except SceneError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    out = Path(getattr(args, "out", None) or Path("runs") / f"{scene.name}-fem3d")
    try:
        result = simulate(scene, progress=not getattr(args, "quiet", False), out=out,
                          resume=bool(getattr(args, "resume", False)),
                          start_from=getattr(args, "start_from", None))
    except SceneError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except Fem3dError as err:
        print(f"error: {err}\n(the states up to the last good one are in {out})",
              file=sys.stderr)
        return 2
    print_summary(result, out)
    info = result.mesh_info
    s = result.stats
    print(f"3D mesh          {info['mesh']}: {info['n_elements']} hex, {info['n_dofs']} dofs; "
          f"{s['newton_iterations']} Newton iterations, {s['factorizations']} factorizations")
    print(f"ParaView         {out}/fields.pvd")
    return 0
