"""``swarmpath-radio``: the Crazyradio bridge (``--backend sim``: simulated drones; ``--backend cflib
--crazyflies FILE``: real Crazyflies through cflib)."""

from __future__ import annotations

import sys

from services.radio_bridge.backend import BackendOptions
from services.radio_bridge.node import RadioNode
from services.radio_bridge.registry import BACKENDS, backend_factory
from services.radio_bridge.sim_backend import MODELS
from shared.runtime import run_service, service_parser


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("SwarmPath radio bridge", prog="swarmpath-radio")
    parser.add_argument("--backend", choices=sorted(BACKENDS), default="sim",
                        help="drone backend (default %(default)s)")
    parser.add_argument("--model", choices=MODELS, default="point",
                        help="simulated drone model: point (second-order tracking) or quadrotor (identified "
                             "Crazyflie 2.x dynamics under a firmware-like controller) (default %(default)s)")
    parser.add_argument("--crazyflies", metavar="FILE.yaml",
                        help="the fleet (Crazyswarm2's crazyflies.yaml shape), with --backend cflib")
    parser.add_argument("--force", action="store_true", help="fly even above a Crazyradio's packet budget")
    parser.add_argument("--dongle", metavar="radio://N",
                        help="with --backend cflib: fly only the fleet's drones on this Crazyradio (a bridge per "
                             "dongle; swarmpath run starts one each when the fleet has several)")
    parser.add_argument("--rate", type=float, default=100.0, help="backend loop rate [Hz] (default %(default)s)")
    args = parser.parse_args(argv)
    if not 1.0 <= args.rate <= 1000.0:
        parser.error("--rate must be within 1..1000 Hz")
    if args.dongle and args.backend != "cflib":
        parser.error("--dongle needs --backend cflib")

    options = BackendOptions(model=args.model, crazyflies=args.crazyflies, force=args.force, dongle=args.dongle)

    def make(ctx):
        return RadioNode(ctx, backend_factory(args.backend)(ctx.scenario, options), args.rate)

    return run_service("radio", args, make)


if __name__ == "__main__":
    sys.exit(main())
