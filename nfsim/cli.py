"""Command line: ``nfsim`` (= ``nfsim compare``) compares the tracking schemes; ``nfsim report`` prints the
beam analysis of a DMA; ``nfsim simulate`` runs one link; ``nfsim view`` replays a recording."""

from __future__ import annotations

import argparse
import re
import sys

import numpy as np

from ._validate import NfsimTypeError, NfsimValueError

__all__ = ["main", "one_line"]


def _add_dma_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("DMA (defaults: the chapter's)")
    g.add_argument("--microstrips", type=int, default=10, help="N_m")
    g.add_argument("--elements", type=int, default=200, help="N_e per microstrip")
    g.add_argument("--wavelength", type=float, default=0.01, help="lambda [m]")
    g.add_argument("--height", type=float, default=1.0, help="z0 [m]")
    g.add_argument("--attenuation", type=float, default=0.0, help="alpha [1/m]")


def _dma(args):
    from .physics import DMA

    return DMA(n_microstrips=args.microstrips, n_elements=args.elements, wavelength=args.wavelength,
               height=args.height, attenuation=args.attenuation)


def _report(args) -> int:
    from .report import format_report

    print(format_report(_dma(args), phi=np.deg2rad(args.phi_deg), kappa=args.kappa, delta=args.delta,
                        speed=args.speed))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="nfsim", description=__doc__)
    sub = parser.add_subparsers(dest="command")
    rep = sub.add_parser("report", help="beam analysis of a DMA (the default with options only)")
    _add_dma_args(rep)
    rep.add_argument("--kappa", type=float, default=0.5, help="QoS gain fraction in (0, 1)")
    rep.add_argument("--delta", type=float, default=0.99, help="grid resolution fraction in (0, 1)")
    rep.add_argument("--phi-deg", type=float, default=90.0, help="azimuth [deg]")
    rep.add_argument("--speed", type=float, default=10.0, help="UE speed [m/s]")
    rep.set_defaults(func=_report)
    from .study.commands import add_study_commands

    add_study_commands(sub)
    from .sim.commands import add_sim_commands

    add_sim_commands(sub, _add_dma_args, _dma)
    from .viewer import add_view_command

    add_view_command(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv:
        argv = ["compare"]
    elif argv[0].startswith("-") and argv[0] not in ("-h", "--help"):
        argv = ["report", *argv]
    args = parser.parse_args(_joined_negative_pairs(argv))
    try:
        return args.func(args)
    except (NfsimValueError, NfsimTypeError) as exc:
        print(f"nfsim: error: {one_line(str(exc))}", file=sys.stderr)
        return 2


def _joined_negative_pairs(argv: list[str]) -> list[str]:
    """``--block -1,0.1`` as ``--block=-1,0.1``: argparse takes a value starting with '-' that is not one number for
    an option and refuses it as "expected one argument"; joined, the value reaches its own check."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] == "--block" and i + 1 < len(argv) and re.fullmatch(r"-[\d.]\S*", argv[i + 1]):
            out.append(f"--block={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def one_line(text: str) -> str:
    """The message with control characters escaped (a key or a path holding a newline stays on one line)."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
