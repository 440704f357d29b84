"""The study commands of the CLI: ``nfsim run SCENARIO --out DIR`` and ``nfsim figures DIR``."""

from __future__ import annotations

import argparse
import os
import sys
import warnings

__all__ = ["add_study_commands"]


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer (got {text!r})") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (got {value})")
    return value


def _run(args) -> int:
    from .cluster import InsecureSchedulerWarning

    with warnings.catch_warnings():  # restores the warning machinery afterwards (tests call main() in-process)
        shown = warnings.showwarning

        def one_line(message, category, *rest, **kw):
            # nfsim's own warnings as one "nfsim: warning: ..." line (the default adds the source line)
            if issubclass(category, InsecureSchedulerWarning):
                print(f"nfsim: warning: {message}", file=sys.stderr)
            else:
                shown(message, category, *rest, **kw)

        warnings.showwarning = one_line
        warnings.simplefilter("default", InsecureSchedulerWarning)  # shown even under -W error: never a traceback
        return _run_study(args)


def _run_study(args) -> int:
    from .._validate import check_output_folder
    from .cluster import ClientTLS
    from .runner import run_study
    from .scenario import load_scenario

    os.environ.setdefault("CI", "1")  # keep any rerun tooling from phoning home
    check_output_folder("--out", args.out)  # before any work (run_study creates it)
    scenario = load_scenario(args.scenario)
    if args.trajectories is not None or args.seed is not None:
        scenario = scenario.with_overrides(trajectories=args.trajectories, seed=args.seed)
    if args.workers is not None and args.scheduler:
        from .storage import StudyError

        raise StudyError("give either --workers or --scheduler, not both")
    tls = ClientTLS.from_options(args.tls_ca_file, args.tls_cert, args.tls_key)
    workers = 2 if args.workers is None else args.workers
    try:
        counts = run_study(scenario, args.out, workers=workers, scheduler=args.scheduler, tls=tls,
                           record_first=args.record_first)
    except KeyboardInterrupt:
        print(f"nfsim: interrupted; finished tasks are kept in {args.out}/parts: re-run the same command to resume",
              file=sys.stderr)
        return 130
    print(f"{scenario.name}: {counts['tasks']} tasks ({counts['ran']} run, {counts['reused']} reused) -> "
          f"{args.out}/summary.csv, {args.out}/aggregate.csv")
    return 0


def _figures(args) -> int:
    from .._validate import check_input_folder, check_output_folder
    from .figures import draw_figures

    check_input_folder("folder", args.folder)
    check_output_folder("folder", args.folder)  # the PNGs are written into it
    for path in draw_figures(args.folder):
        print(path)
    return 0


def add_study_commands(sub) -> None:
    """Register ``run`` and ``figures`` on an argparse sub-parser collection."""
    run = sub.add_parser("run", help="run (or resume) a Monte-Carlo study from a scenario file")
    run.add_argument("scenario", help="scenario TOML file (see scenarios/)")
    run.add_argument("--out", required=True,
                     help="output folder (parts, summary.csv, aggregate.csv), created with its parents if missing")
    run.add_argument("--trajectories", type=_positive_int, help="trajectories per point (overrides the file)")
    run.add_argument("--seed", type=_positive_int, help="study seed (overrides the file)")
    run.add_argument("--workers", type=_positive_int, help="local Dask workers (default 2; 0 = serial, in-process)")
    run.add_argument("--scheduler", metavar="ADDR",
                     help="address of a running Dask scheduler: tls://HOST:8786 with the --tls-* files "
                          "(tcp://127.0.0.1:8786 on loopback only)")
    tls = run.add_argument_group("TLS to a --scheduler tls://... (README, 'On a Dask cluster')")
    tls.add_argument("--tls-ca-file", metavar="PEM", help="the CA that signed the cluster's certificates")
    tls.add_argument("--tls-cert", metavar="PEM", help="this client's certificate, signed by that CA")
    tls.add_argument("--tls-key", metavar="PEM", help="its private key, unencrypted (omit if it is in --tls-cert)")
    run.add_argument("--record-first", type=_positive_int, default=0, metavar="K",
                     help="record the first K trajectories of every point and scheme as Rerun files")
    run.set_defaults(func=_run)
    fig = sub.add_parser("figures", help="draw the figures of a finished study")
    fig.add_argument("folder", help="the --out folder of `nfsim run`")
    fig.set_defaults(func=_figures)
