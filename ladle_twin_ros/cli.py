"""`ladle-twin` command line entry point."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def _cmd_demo(args: argparse.Namespace) -> int:
    from ladle_twin_ros.io.bag import MESSAGE_NAMES, typestore  # noqa: PLC0415

    store = typestore()
    print("ladle-twin demo: the graph and the physics are not built yet; checking the plumbing.")
    for name in MESSAGE_NAMES:
        print(f"  ladle_twin_msgs/msg/{name}: {store.hash_rihs01(f'ladle_twin_msgs/msg/{name}')}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ladle-twin", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the main job on the shipped sample bag")
    demo.add_argument("--out", default="out", help="folder for the outputs (default: out)")
    demo.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    result: int = args.func(args)
    return result


if __name__ == "__main__":
    sys.exit(main())
