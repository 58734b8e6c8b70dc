"""``scanvib ui``: the design page in the browser (:mod:`scanvib.ui`), on 127.0.0.1 only.

The server runs until it is told to stop: Ctrl-C (SIGINT), SIGTERM (``kill``, a
service manager) or SIGHUP (its terminal closed). Each is the normal way to end a
server, so each stops it and every worker process and exits 0 after the line
``scanvib ui: stopped`` (:func:`scanvib.ui.server.serve`). Only a signal while the
command is still loading Panel, before anything was started, ends it as any interrupted
command ends (130 or 143, :mod:`scanvib_launch`).
"""

from __future__ import annotations

import argparse
import importlib.util

from scanvib.cli.common import config_from_args
from scanvib.errors import ConfigError

__all__ = ["DEFAULT_PORT", "cmd_ui"]

#: The port of ``scanvib ui`` without ``--port`` (Bokeh's).
DEFAULT_PORT = 5006


def cmd_ui(args: argparse.Namespace) -> int:
    """Serve the page for the configuration of the parameter flags until Ctrl-C, SIGTERM or
    SIGHUP (exit 0)."""
    from scanvib.suite import SUITE_BASE

    config = config_from_args(args, SUITE_BASE)
    if importlib.util.find_spec("panel") is None:
        raise ConfigError(
            "scanvib ui needs Panel, which is not installed; allowed: pip install 'scanvib[ui]'"
        )
    from scanvib.ui.server import check_port, serve
    from scanvib.ui.state import rig_from_preset

    check_port(args.port)
    serve(rig_from_preset(args.preset, config), args.port, browser=not args.no_browser)
    return 0
