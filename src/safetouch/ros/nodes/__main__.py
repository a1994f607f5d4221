"""``python -m safetouch.ros.nodes KIND [options]``: run one live node."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from safetouch.errors import SafetouchError
from safetouch.ros.nodes import NODE_MODULES
from safetouch.ros.nodes.base import NodeOptions, add_session_arguments


def parse(argv: Sequence[str] | None = None) -> tuple[str, NodeOptions]:
    """The node kind and its options from the command line."""
    p = argparse.ArgumentParser(prog="python -m safetouch.ros.nodes")
    p.add_argument("kind", choices=sorted(NODE_MODULES))
    p.add_argument("--scenario", required=True)
    p.add_argument("--connect", action="append", default=[])
    add_session_arguments(p)
    p.add_argument("--state-timeout-periods", type=float, default=3.0)
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    opts = NodeOptions.from_args(
        a,
        connect=tuple(a.connect) or NodeOptions("").connect,
        state_timeout_periods=a.state_timeout_periods,
        out=a.out,
    )
    return a.kind, opts


def main(argv: Sequence[str] | None = None) -> int:
    """Run the node; a SafetouchError prints one line and exits 1."""
    kind, opts = parse(argv)
    try:
        return int(importlib.import_module(NODE_MODULES[kind]).run(opts))
    except SafetouchError as err:
        print(f"[{kind}] error: {' '.join(str(err).split())}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
