"""The one place CLI flags become a Zenoh configuration.

Default: client mode, multicast scouting off, connected to a router at tcp/127.0.0.1:7447
(start one with ``swarmpath router``), listening nowhere: every message goes through a router, which is
where a secured bus checks it (a Zenoh peer would listen on a random port of every interface and link
to the other peers directly). A ``--zenoh-config FILE.json5`` is loaded first and
the flags given on the command line override it; its mode and endpoints count unless a flag is given.

Zenoh's own threads: one (``ZENOH_RUNTIME_DEFAULT``) unless ``ZENOH_RUNTIME`` is set, see below.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import zenoh

from shared.keys import DEFAULT_NAMESPACE

DEFAULT_ROUTER = "tcp/127.0.0.1:7447"
MODES = ("peer", "client", "router")
DEFAULT_MODE = "client"
MAX_MESSAGE_BYTES = 2 * 1024 * 1024
"""Zenoh's own limit on a message it will reassemble [bytes] (its default is 1 GiB): above the largest
valid SwarmPath message (``max(MAX_BYTES)`` in shared/messages.py), far below what would hurt a host."""


ZENOH_RUNTIME_ENV = "ZENOH_RUNTIME"
ZENOH_RUNTIME_DEFAULT = ("(rx: (handover: app), tx: (handover: app), net: (handover: app), acc: (handover: app), "
                         "app: (worker_threads: 1))")
"""Zenoh's async work in one thread per process (its default: six threads, two of them receiving). Our
processes send and receive a few hundred messages a second, and on this kind of machine every thread
wake-up costs tens of microseconds: with one thread, the 50-drone stack's context switches halve (9,400 ->
4,700 a second) and the router's CPU drops from 0.08 to 0.04-0.05 core (docs/speed.md). Callbacks only
copy into a mailbox (shared/runtime.py), so nothing blocks that thread. A ``ZENOH_RUNTIME`` set in the
environment (Zenoh's own RON syntax) is kept as it is."""


def use_default_runtime() -> None:
    """Set ``ZENOH_RUNTIME`` to :data:`ZENOH_RUNTIME_DEFAULT` unless it is set; call before the first session
    opens (Zenoh reads it once, when it starts its runtime). Child processes inherit it."""
    os.environ.setdefault(ZENOH_RUNTIME_ENV, ZENOH_RUNTIME_DEFAULT)


class ZenohConfigError(ValueError):
    """A Zenoh flag or config file that cannot be used."""


def add_zenoh_args(parser: argparse.ArgumentParser) -> None:
    """Add the Zenoh and namespace flags every SwarmPath process takes."""
    group = parser.add_argument_group("zenoh")
    group.add_argument("--connect", action="append", metavar="ENDPOINT",
                       help=f"endpoint to connect to, repeatable (default {DEFAULT_ROUTER})")
    group.add_argument("--listen", action="append", metavar="ENDPOINT", help="endpoint to listen on, repeatable")
    group.add_argument("--mode", choices=MODES, help="Zenoh session mode (default client)")
    group.add_argument("--zenoh-config", metavar="FILE.json5", help="Zenoh configuration file loaded first")
    group.add_argument("--namespace", default=DEFAULT_NAMESPACE, help="key expression prefix (default %(default)s)")


_ZENOH_DEFAULT_MAX = 1 << 30


def zenoh_config(connect: list[str] | None = None, listen: list[str] | None = None, mode: str | None = None,
                 config_file: str | None = None) -> zenoh.Config:
    """Build a Zenoh config; a file's settings apply unless a flag overrides them (and Zenoh's threads, unless
    already chosen: :func:`use_default_runtime`)."""
    use_default_runtime()
    if config_file:
        if not Path(config_file).is_file():
            raise ZenohConfigError(f"{config_file}: no such Zenoh config file")
        try:
            conf = zenoh.Config.from_file(config_file)
        except Exception as exc:  # zenoh raises ZError with the parser's message
            raise ZenohConfigError(f"{config_file}: invalid Zenoh config ({exc})") from None
    else:
        conf = zenoh.Config()
        if connect is None and mode != "router":
            connect = [DEFAULT_ROUTER]
    try:
        _no_accidental_listeners(conf, mode or json.loads(conf.get_json("mode")) or DEFAULT_MODE, listen)
        if not config_file or conf.get_json("transport/link/rx/max_message_size") == str(_ZENOH_DEFAULT_MAX):
            conf.insert_json5("transport/link/rx/max_message_size", str(MAX_MESSAGE_BYTES))
        if mode or not config_file:
            conf.insert_json5("mode", json.dumps(mode or DEFAULT_MODE))
        if connect:
            conf.insert_json5("connect/endpoints", json.dumps(connect))
        if listen:
            conf.insert_json5("listen/endpoints", json.dumps(listen))
    except Exception as exc:
        raise ZenohConfigError(f"bad Zenoh endpoint ({exc})") from None
    return conf


def _no_accidental_listeners(conf: zenoh.Config, mode: str, listen: list[str] | None) -> None:
    """Where neither a flag nor the config file says otherwise: no multicast scouting (it listens on every
    interface), and a peer or client listens nowhere (it is reached through its router), a router on
    ``DEFAULT_ROUTER`` only (Zenoh's own default is ``tcp/[::]:7447``, every interface)."""
    if conf.get_json("scouting/multicast/enabled") == "null":
        conf.insert_json5("scouting/multicast/enabled", "false")
    if listen is None and isinstance(json.loads(conf.get_json("listen/endpoints")), dict):
        conf.insert_json5("listen/endpoints", json.dumps([DEFAULT_ROUTER] if mode == "router" else []))


def open_session(conf: zenoh.Config, prog: str) -> zenoh.Session | None:
    """Open a Zenoh session, or say in one line why not (``prog: cannot open ...``) and return None."""
    try:
        return zenoh.open(conf)
    except Exception as exc:  # zenoh raises ZError with the transport's message
        print(f"{prog}: cannot open Zenoh session ({exc})", file=sys.stderr)
        return None


def listen_endpoints(conf: zenoh.Config) -> list[str]:
    """The endpoints ``conf`` listens on (for a router's ready line)."""
    endpoints = json.loads(conf.get_json("listen/endpoints"))
    if isinstance(endpoints, dict):  # Zenoh's per-mode default
        endpoints = endpoints.get(json.loads(conf.get_json("mode")) or "peer", [])  # Zenoh's own default mode
    return list(endpoints)


def config_from_args(args: argparse.Namespace, default_mode: str = DEFAULT_MODE) -> zenoh.Config:
    """The Zenoh config the parsed flags of :func:`add_zenoh_args` describe.

    Services and tools are clients of a router by default: a client gets every declaration through its
    router before ``zenoh.open`` returns, so its first put or query reaches every service, and it needs no
    listener of its own. ``--mode peer`` (with ``--listen``) links processes directly where a lab wants it.
    """
    mode = args.mode or (None if args.zenoh_config else default_mode)  # a config file's mode counts
    return zenoh_config(args.connect, args.listen, mode, args.zenoh_config)
