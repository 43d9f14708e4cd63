"""`ehsjax certify`: the conditions (72) and Lemma 3's bounds for an NDSO design."""

from __future__ import annotations

from ..._certificate import certify
from .._certificate_table import format_certificate
from .._inputs import load_json_object
from .._io import write_json
from ._common import CLIError, add_common, setup

HELP = "stability conditions (72), Gamma1, Gamma2, C (69), Tc (70), bound (71)"


def add_arguments(p):
    add_common(p)
    p.add_argument("--bounds", default=None, help="JSON of the bounds the paper leaves unknown (see docs)")
    p.add_argument("--lambda0", type=float, default=0.5)
    p.add_argument("--json", default=None)


def run(args) -> int:
    if not args.controller.startswith("proposed"):
        raise CLIError(f"the certificate (72) is for the proposed controller; got --controller {args.controller!r}")
    if not (0 < args.lambda0 < 1):
        raise CLIError(f"--lambda0 must be in (0, 1); got {args.lambda0}")
    plant, controller, _ = setup(args)
    bounds = load_json_object(args.bounds, "bounds") if args.bounds else None
    cert = certify(controller, plant, bounds=bounds, lambda0=args.lambda0)
    print(f"Stability certificate (72) for {controller.display_name()!r} on preset {args.preset!r}")
    print(format_certificate(cert))
    if args.json:
        d = cert.to_dict()
        d.update(preset=args.preset, controller=args.controller, gains=controller.gains())
        write_json(args.json, d)
        print(f"wrote {args.json}")
    return 0
