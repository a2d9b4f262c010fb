"""`activepusher object add NAME --mesh PATH`: bring your own object. The mesh becomes
`assets/NAME/` (CoACD convex pieces, the visual mesh, its MJCF) and `configs/objects/NAME.yaml`
with the measured extents; then `collect`, `learn`, `plan --object NAME` and sweeps
(`--set objects=[NAME]`) use it like the YCB objects. Every check runs before anything is written."""

from __future__ import annotations

import argparse

from orchestration.cli import options


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("object", help="manage objects: `object add NAME --mesh PATH` imports your own mesh")
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    a = actions.add_parser("add", help="import a mesh (OBJ/STL, metres) as a new object")
    a.add_argument("name", help="object name (lower-case letters, digits, _)")
    a.add_argument("--mesh", type=options.input_file("--mesh"), required=True,
                   help="a watertight OBJ or STL surface mesh, in metres")
    a.add_argument("--mass", type=float, default=0.2, help="mass in kg (default 0.2)")
    a.add_argument("--friction", type=float, default=0.2, help="sliding friction with the table and the rod (default 0.2)")
    pose = a.add_mutually_exclusive_group()
    pose.add_argument("--upright", dest="flat", action="store_false",
                      help="rest it in the stable pose nearest to how the mesh is modelled (+z up; default)")
    pose.add_argument("--flat", dest="flat", action="store_true",
                      help="rest it in its most stable pose (largest support, e.g. a box on its broad face)")
    a.add_argument("--force", action="store_true", help="overwrite an existing object of that name")
    a.set_defaults(func=run, flat=False)


def run(args: argparse.Namespace) -> int:
    from components.simulation.object_import import import_object

    done = import_object(args.name, args.mesh, mass=args.mass, friction=args.friction, flat=args.flat,
                         force=args.force)
    print(done.summary())
    return 0
