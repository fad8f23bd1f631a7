"""The `catenary-hil` command line: a thin layer over the library.

Each subcommand parses its flags and calls one function `main(args) -> int` of the module that
owns the job; modules are imported only in the branch that needs them, so `catenary-hil --help`
stays fast and a plotting or FMU-building import never slows an unrelated command.
"""

from __future__ import annotations

import sys

from .cosim import stop

# first of all, when this module is the program (the console script, python -m): a Ctrl-C from
# here on is held, not lost and never a traceback (orchestrator/cosim/stop.py); a library import
# (tests calling main) leaves the process's handlers alone until main
if sys.argv and sys.argv[0].replace("\\", "/").rsplit("/", 1)[-1] in ("catenary-hil", "catenary-hil.exe", "cli.py"):
    stop.install(hold=True)

import argparse  # noqa: E402
import importlib  # noqa: E402
import os  # noqa: E402

from fmus import registry  # noqa: E402  (the model table: data only, no model is imported)

# subcommand -> module whose main(args) runs it
HANDLERS = {
    "build": "fmus.build",
    "run": "orchestrator.run",
    "scenarios": "orchestrator.scenario",
    "stiffness": "fmus.catenary_modal.stiffness",
    "validate": "orchestrator.study.validate",
    "export-ssp": "orchestrator.exports.ssp",
    "compare": "orchestrator.reports.plots",
    "paper": "orchestrator.study.paper",
    "line": "orchestrator.reports.line_report",
    "route": "orchestrator.reports.route_report",
    "rt-bench": "orchestrator.rtbench",
    "sweep": "orchestrator.study.sweep",
    "hil": "orchestrator.study.hil",
}


def _build_commands(sub, fmus: str) -> None:
    """The FMUs: `build`."""
    b = sub.add_parser("build", help="build the FMUs")
    b.add_argument("--out", default="build/fmus", help="output folder (default build/fmus)")
    b.add_argument("--only", nargs="*", default=None,
                   help=f"build only these FMUs: {fmus}")
    b.add_argument("--preset", default=None, help="modal preset baked into the native FMU (default: its default)")
    b.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="parameter override baked into the native FMU (repeatable)")
    b.add_argument("--embedded", action="store_true",
                   help="native FMU for embedded targets: step data compiled into the C sources, no file reading")
    b.add_argument("--fmi3", action="store_true",
                   help="native FMU for FMI 3.0 co-simulation (<name>_fmi3.fmu; FMI 2.0 is the default)")
    b.add_argument("--platforms", nargs="+", default=None, choices=["all", "linux64", "win64", "darwin64"],
                   help="platforms of the native FMUs' binaries (default: this machine's; 'all' cross-compiles "
                        "with zig for linux64, win64 and darwin64, into a build variant of its own)")
    b.add_argument("--line", default=None, metavar="FILE|PRESET",
                   help="line baked into the native FMU: a preset name or a line file (its values become constants)")


def _run_commands(sub, catenaries: list[str]) -> None:
    """One coupled system: `run`, `scenarios`, `export-ssp`, `compare`, `hil`, `rt-bench`."""
    r = sub.add_parser("run", help="run a coupled pantograph-catenary simulation")
    r.add_argument("scenario", nargs="?", default=None, help="scenario TOML file or shipped scenario name")
    r.add_argument("--catenary", choices=catenaries, default=None, help="catenary model")
    r.add_argument("--speed", type=float, default=None, help="train speed (km/h)")
    r.add_argument("--out", default=None, help="results folder (default out/<scenario>)")
    r.add_argument("--coupling", choices=["gauss-seidel", "jacobi"], default=None)
    r.add_argument("--realtime", action="store_true", help="pace the loop to wall-clock time (soft real time)")
    r.add_argument("--no-plots", action="store_true", help="do not draw the plots")
    r.add_argument("--overwrite", action="store_true", help="replace the results of an earlier run in the folder")
    r.add_argument("--spread", type=int, default=None, metavar="N",
                   help="repeat the run N times perturbed at round-off level and give every statistic its spread")

    sub.add_parser("scenarios", help="list the shipped scenarios")

    e = sub.add_parser("export-ssp", help="write a scenario's coupled system as an SSP file")
    e.add_argument("scenario", help="scenario TOML file or shipped scenario name")
    e.add_argument("--catenary", choices=catenaries, default=None)
    e.add_argument("--out", default=None, help="SSP file (default out/<scenario>.ssp)")
    e.add_argument("--native", action="store_true", help="Python-free FMUs only: the native catenary and pantographs")

    c = sub.add_parser("compare", help="comparison plots of several result folders")
    c.add_argument("folders", nargs="+")
    c.add_argument("--out", default="out/compare")

    hi = sub.add_parser("hil", help="ideal coupling against the virtual HIL rig, without and with compensation")
    hi.add_argument("scenario", help="scenario TOML file or shipped scenario name")
    hi.add_argument("--rig", default=None, help="TOML file with the rig's parameters ([rig] table or top-level keys)")
    hi.add_argument("--out", default=None, help="output folder (default out/hil-<scenario>)")
    hi.add_argument("--robustness", action="store_true",
                    help="also run the rig with its actuator bandwidth halved and with its delays doubled")
    hi.add_argument("--against", default=None, metavar="PRESET",
                    help="also run pantograph PRESET (e.g. 3mass-hw) ideal and on the compensated rig")
    hi.add_argument("--each", action="store_true", help="also run each compensation alone")
    hi.add_argument("--identify", action="store_true",
                    help="the rig identifies its actuators (multisine) before each test and compensates with that")
    hi.add_argument("--open-loop", type=int, nargs="?", const=4, default=None, metavar="N",
                    help="also the paper's open-loop HILS, iterated N times (default 4)")

    rb = sub.add_parser("rt-bench", help="native catenary + C pantograph at 2 kHz with hard deadlines, measured")
    rb.add_argument("--seconds", type=float, default=10.0, help="run length (s, default 10)")
    rb.add_argument("--out", default="out/rt-bench", help="output folder (rt.json, rt_hist.png)")
    rb.add_argument("--scenario", default=None, help="scenario (one pantograph; default: the shipped default)")
    rb.add_argument("--catenary", default=None,
                    help="native catenary (default: the default catenary's native build; fe-window-native takes routes)")


def _line_commands(sub) -> None:
    """The statics of a line: `stiffness`, `line`, `route`."""
    s = sub.add_parser("stiffness", help="static stiffness of the contact wire along a span (paper Figure 4)")
    s.add_argument("--catenary", choices=["modal", "fe"], default="modal", help="catenary model")
    s.add_argument("--preset", default="3s-75-115", help="modal catenary preset")
    s.add_argument("--line", default="c270", help="line preset or line file")
    s.add_argument("--force", type=float, default=100.0, help="static contact force (N)")
    s.add_argument("--points", type=int, default=115, help="points along the span")
    s.add_argument("--out", default="out/stiffness", help="output folder")

    ln = sub.add_parser("line", help="static design, wave speeds, static stiffness and stability bound of a line")
    ln.add_argument("line", help="line preset name or line file")
    ln.add_argument("--speed", type=float, default=300.0, help="train speed to compare with the wave speeds (km/h)")
    ln.add_argument("--force", type=float, default=100.0, help="static contact force of the stiffness (N)")
    ln.add_argument("--points", type=int, default=58, help="points along the span")
    ln.add_argument("--preset", default="3s-75-115", help="modal catenary preset of the modal stiffness and bound")
    ln.add_argument("--out", default="out/line", help="output folder")
    ln.add_argument("--no-plots", action="store_true", help="do not draw the plots")

    ro = sub.add_parser("route", help="static design and profile of a route (tension sections joined by overlaps)")
    ro.add_argument("route", help="route preset name or route file")
    ro.add_argument("--out", default="out/route", help="output folder (route.json, profile.png)")
    ro.add_argument("--stiffness", type=float, default=None, metavar="N",
                    help="also the FE static stiffness of every contact wire along the route at this force (N)")
    ro.add_argument("--no-plots", action="store_true", help="do not draw the profile")


def _study_commands(sub, catenaries: list[str]) -> None:
    """Many runs: `validate`, `paper`, `sweep`."""
    v = sub.add_parser("validate", help="acceptance tests (EN 50318)")
    v.add_argument("reference", choices=["en50318"], help="the acceptance test")
    v.add_argument("--catenary", choices=catenaries, default="fe")
    v.add_argument("--out", default="out/validate-en50318")
    v.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run the two speeds on this Dask cluster")
    v.add_argument("--spread", type=int, default=None, metavar="N",
                   help="run each speed N times perturbed at round-off level and give each value its spread")

    pa = sub.add_parser("paper", help="reproduce the reference paper's numerical experiments (section 4)")
    pa.add_argument("--out", default="out/paper")
    pa.add_argument("--sweep", action="store_true", help="convergence study of the modal basis against FE")
    pa.add_argument("--spread", type=int, default=None, metavar="N",
                    help="run each coupled configuration N times perturbed at round-off level: Table 3 with spreads")
    pa.add_argument("--jobs", type=int, default=None, help="parallel runs (default: the cores there are)")
    pa.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run the jobs on the Dask cluster of this scheduler (e.g. tcp://127.0.0.1:8786)")

    sw = sub.add_parser("sweep", help="a design study: a grid and/or random samples of scenario changes")
    sw.add_argument("study", help="study TOML file")
    sw.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="Dask scheduler to run on (default: a local cluster on the cores there are)")
    sw.add_argument("--out", default=None, help="output folder (default out/<study>)")
    sw.add_argument("--jobs", type=int, default=None, help="workers of the local cluster (default: the cores there are)")


def parser() -> argparse.ArgumentParser:
    """The command line: one group of subcommands per function, in the order of --help."""
    p = argparse.ArgumentParser(prog="catenary-hil", description=__doc__.splitlines()[0])
    catenaries = registry.words("catenary")
    sub = p.add_subparsers(dest="command", required=True)
    _build_commands(sub, "; ".join(f"{m.fmu}: {m.summary}" for m in registry.models()))
    _run_commands(sub, catenaries)
    _line_commands(sub)
    _study_commands(sub, catenaries)
    return p


# commands whose run holds a stop signal until its stepping loop, so that run.json says how it ended
HOLD_SIGNALS = ("run",)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    hold = bool(argv) and argv[0] in HOLD_SIGNALS
    stop.install(hold=hold)
    try:
        if stop.pending() is not None and not hold:  # received while this module was imported
            raise stop.Interrupted(stop.pending())
        return _main(argv)
    except KeyboardInterrupt as e:  # outside any stepping loop (e.g. while importing)
        why = stop.NAMES.get(getattr(e, "signum", 2), "SIGINT (Ctrl-C)")
        print(f"interrupted by {why} before any run began; nothing was written", file=sys.stderr)
        return getattr(e, "exit_code", 130)
    finally:
        stop.uninstall()


def _main(argv: list[str]) -> int:
    args = parser().parse_args(argv)
    name = HANDLERS[args.command]
    if args.command == "paper" and args.sweep:
        name = "orchestrator.study.paper_sweep"
    module = importlib.import_module(name)
    try:
        code = int(module.main(args) or 0)
        held = stop.pending()
        if held is not None and code == 0:  # held (in an FMU call, or for a loop) and never acted on
            raise stop.Interrupted(held)
        return code
    except KeyboardInterrupt as e:
        print(f"interrupted by {e}" if str(e) else "interrupted", file=sys.stderr)
        return getattr(e, "exit_code", 130)
    except Exception as e:  # the last net: one line, never a traceback (CATENARY_HIL_TRACEBACK=1 shows it)
        if os.environ.get("CATENARY_HIL_TRACEBACK"):
            raise
        msg = " ".join(str(e).split()) or "no message"
        print(f"error: {args.command}: {type(e).__name__}: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
