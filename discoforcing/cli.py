"""``discoforcing SUBCOMMAND``: one entry point; each subcommand lives in
``discoforcing/commands/<name>.py`` with ``register(subparsers)`` and imports its heavy
modules lazily so ``--help`` stays fast."""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import discoforcing.commands as commands_pkg


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="discoforcing", description="Live music-driven dance generation (DiscoForcing).")
    sub = parser.add_subparsers(dest="command", required=True)
    for info in sorted(pkgutil.iter_modules(commands_pkg.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"discoforcing.commands.{info.name}")
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        rc = args.func(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (ValueError, FileNotFoundError, RuntimeError) as e:
        # Bad input gets one clear line, not a traceback.
        print(f"discoforcing {args.command}: error: {e}", file=sys.stderr)
        return 2
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
