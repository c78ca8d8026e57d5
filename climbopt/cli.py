"""The ``climbopt`` command line.

Exit codes (README, "Statuses and exit codes"): 0 optimal; 2 bad spec or command line (nothing
solved, nothing written); 3 any other status (the run folder and the MLflow run are still written).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from climbopt.errors import SpecError
from climbopt.runs.interrupt import forget_handled


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse exits 2 on bad command lines, as we want
        self.print_usage(sys.stderr)
        print(f"climbopt: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _spec_args(p):
    p.add_argument("spec", help="run spec (TOML)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="SECTION.KEY=VALUE", help="override a spec field (repeatable)")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="climbopt", description=__doc__.splitlines()[0])
    from climbopt import __version__

    ap.add_argument("--version", action="version", version=f"climbopt {__version__}")
    ap.add_argument("--plugins-dir", type=Path, default=None, metavar="DIR",
                    help="load every *.py file in DIR as a plugin (before the subcommand; "
                    "the same as CLIMBOPT_PLUGINS_DIR=DIR, which sweep workers inherit)")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="solve one spec, verify, save and track it")
    _spec_args(r)
    r.add_argument("--out", type=Path, default=None, help="run folder (default runs/out/...)")
    r.add_argument("--no-track", action="store_true", help="do not log to MLflow")
    r.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    r.add_argument("--no-sensitivity", action="store_true",
                   help="skip the optimum's sensitivities to every parameter and limit")
    r.add_argument("--multistart", default=None, metavar="GUESS,GUESS,...",
                   help="solve from each named initial guess in parallel first, then finish "
                   "the run warm-started from the best optimum (all guesses logged)")
    loud = r.add_mutually_exclusive_group()
    loud.add_argument("--quiet", action="store_true",
                      help="no live progress line on stderr")
    loud.add_argument("--verbose", action="store_true",
                      help="IPOPT's full output on the console (instead of ipopt.log)")
    sub.add_parser("plugins", help="list the registered plugins")
    lg = sub.add_parser("log", help="log saved run folders to the MLflow store (runs that were "
                        "not tracked, e.g. when the store was unwritable)")
    lg.add_argument("folders", nargs="+", type=Path, metavar="RUN_DIR")
    sw = sub.add_parser("sweep", help="run a spec's [sweep] in parallel, tracked as one parent")
    _spec_args(sw)
    sw.add_argument("--out", type=Path, default=None, help="sweep folder (default runs/out/...)")
    sw.add_argument("--jobs", type=int, default=None, help="parallel workers (default: all "
                    "cores)")
    sw.add_argument("--no-track", action="store_true", help="do not log to MLflow")
    sw.add_argument("--scheduler", default=None, metavar="ADDRESS|local",
                    help="run the points on a Dask cluster (tcp://host:8786; with --jobs N, wait "
                    "for N workers), or 'local' for a LocalCluster of --jobs worker processes "
                    "(docs/cluster.md)")
    sw.add_argument("--resume", action="store_true", help="finish the sweep in --out: points "
                    "that ended with a status are not solved again")
    rp = sub.add_parser("report", help="regenerate the paper's figures and Table III")
    rp.add_argument("--out", type=Path, default=Path("runs/out/report"), help="report folder")
    rp.add_argument("--specs", type=Path, default=Path("runs"), help="folder of the specs")
    rp.add_argument("--jobs", type=int, default=None, help="parallel workers for the sweeps")
    rp.add_argument("--no-track", action="store_true", help="do not log to MLflow")
    rp.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="override a spec field in every run and sweep (repeatable), e.g. "
                    "limits.wall=contact_points")
    from climbopt.studies.compare import add_parser as _compare
    from climbopt.studies.reproduce import add_parser as _reproduce
    from climbopt.studies.scaling_study import add_parser as _scale

    _compare(sub)
    _reproduce(sub)
    _scale(sub)
    from climbopt.animate import add_parser as _animate
    from climbopt.runs.export import add_parser as _export

    _export(sub)
    _animate(sub)
    v = sub.add_parser("validate", help="validate a spec and print it resolved (TOML)")
    _spec_args(v)
    try:
        from climbopt.birds.cli import add_parser as _birds
    except ImportError:
        _birds = None
    if _birds is not None:
        _birds(sub)
    from climbopt.tracking.ui import add_parser as _ui

    _ui(sub)
    return ap


def main(argv=None) -> int:
    try:
        return _main(argv)
    except KeyboardInterrupt:  # Ctrl-C before a command's own handling (its imports, ...)
        print("climbopt: interrupted", file=sys.stderr)
        return 3
    finally:  # main returns a status: any Ctrl-C it saw was handled (even inside exec())
        forget_handled()


def _main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        if args.plugins_dir is not None:
            _use_plugins_dir(args.plugins_dir)
        if args.command == "plugins":
            return _plugins()
        if args.command == "validate":
            return _validate(args)
        if args.command == "compare":
            from climbopt.studies.compare import main_compare

            return main_compare(args)
        if args.command == "reproduce":
            from climbopt.studies.reproduce import main_reproduce

            return main_reproduce(args)
        if args.command == "scale":
            from climbopt.studies.scaling_study import main_scale

            return main_scale(args)
        if args.command == "run":
            from climbopt.runs.interrupt import handling

            with handling():  # Ctrl-C or SIGTERM from the first line: exit 3, never a traceback
                return _run(args)
        if args.command == "log":
            from climbopt.runs.runner import log_folders

            return log_folders(args.folders)
        if args.command == "export":
            from climbopt.runs.export import main_export

            return main_export(args)
        if args.command == "animate":
            from climbopt.animate import main_animate

            return main_animate(args)
        if args.command == "sweep":
            return _sweep(args)
        if args.command == "report":
            from climbopt.studies.report import report

            code, page = report(args.out, args.specs, args.jobs, track=not args.no_track,
                                sets=tuple(args.sets))
            print(f"saved         {page}")
            return code
        if args.command == "birds":
            from climbopt.birds.cli import main_birds

            return main_birds(args)
        if args.command == "ui":
            from climbopt.tracking.ui import main_ui

            return main_ui(args)
    except SpecError as exc:
        print(f"climbopt: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader left (`| head`): what was done is saved; end quietly
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # as a SIGPIPE would
    ap.error(f"unknown command {args.command!r}")
    return 2


def _use_plugins_dir(folder: Path) -> None:
    """Put ``folder`` first in ``CLIMBOPT_PLUGINS_DIR`` (inherited by worker processes) and
    reload the registry."""
    import os

    from climbopt.plugin.registry import DIR_VARIABLE, reset_registry

    if not folder.is_dir():
        raise SpecError("--plugins-dir", f"no folder at {str(folder)!r}")
    rest = os.environ.get(DIR_VARIABLE, "")
    os.environ[DIR_VARIABLE] = os.pathsep.join(s for s in (str(folder.resolve()), rest) if s)
    reset_registry()


def _plugins() -> int:
    from climbopt.plugin.registry import registry

    reg = registry()
    infos = [i for table in reg.plugins.values() for _, i in sorted(table.items())]
    wn = max([len("name")] + [len(i.name) for i in infos]) + 2
    wp = max([len("package")] + [len(i.package) for i in infos]) + 2
    print(f"{'kind':<14}{'name':<{wn}}{'package':<{wp}}version")
    for i in infos:
        print(f"{i.kind:<14}{i.name:<{wn}}{i.package:<{wp}}{i.version}")
    for p in reg.problems:
        print(f"warning: {p}", file=sys.stderr)
    return 0


def _validate(args) -> int:
    """The spec as TOML with every default and the morphology's parameter values filled in;
    for a spec with [sweep], its points."""
    from climbopt.problem.resolve import load_spec, resolve
    from climbopt.tomlw import dumps

    spec = load_spec(args.spec, args.overrides)
    d = spec.to_dict()
    model = resolve(spec).model
    d["morphology"]["params"] = dict(model.params)
    sweep = d.pop("sweep", None)
    comments = {"morphology.params": "parameter values as resolved (SI)"}
    if sweep is not None:
        from climbopt.problem.spec import read_toml
        from climbopt.studies.sweep_plan import plan

        pl = plan(read_toml(args.spec), args.overrides)
        d["sweep"] = {"mode": pl.mode, "continuation": pl.continuation, "metric": pl.metric,
                      "axes": list(pl.axes), "chains": len({p.chain for p in pl.points}),
                      "points": [{"index": p.index, **p.values, "chain": p.chain,
                                  "warm_from": p.warm_from} for p in pl.points]}
        comments["sweep"] = (f"the sweep's {len(pl.points)} points (warm_from: the point "
                             "each starts from)")
    morph = resolve(spec).morphology
    mcls = type(morph)
    notes = {f"morphology.params.{k}": p.unit for k, p in getattr(mcls, "params", {}).items()}
    _resolved_pose(d, notes, spec, morph, model)
    print(dumps(d, comments, notes), end="")
    return 0


def _resolved_pose(d, notes, spec, morph, model) -> None:
    """The start pose's parameters and the damped joints as resolved (defaults filled in)."""
    from climbopt.mechanics.derive import damped_joints
    from climbopt.mechanics.pose import pose_values

    declared = getattr(morph, "pose_params", None) or {}
    if declared and not isinstance(spec.morphology.pose, tuple):
        d["morphology"]["pose"] = pose_values(morph, spec.morphology.pose, params=model.params)
        notes["morphology.pose"] = ("the start pose's parameters (" + ", ".join(
            f"{k} {p.unit}" for k, p in declared.items()) + "), solved for q")
    if spec.morphology.damped is None:
        d["morphology"]["damped"] = list(damped_joints(model.sym.decl))


def _run(args) -> int:
    from climbopt.nlp.status import exit_code
    from climbopt.problem.resolve import load_spec
    from climbopt.runs.progress import LiveLine, run_name
    from climbopt.runs.runner import check_out, run

    live = None
    try:
        spec = load_spec(args.spec, args.overrides)
        if args.out is not None:
            check_out(args.out)
        live = None if (args.quiet or args.verbose) else LiveLine(spec.experiment.name)
        loud = {"solver_options": {"output_file": None}} if args.verbose else {}
        name = run_name(Path(args.spec).stem, args.overrides)
        if args.multistart is not None:
            from climbopt.studies.multistart import run_multistart, table

            sol, folder = run_multistart(spec, args.multistart, args.out,
                                         track=not args.no_track, figures=not args.no_figures,
                                         progress=live, run_name=name,
                                         sensitivity=not args.no_sensitivity, **loud)
        else:
            sol, folder = run(spec, out=args.out, track=not args.no_track,
                              figures=not args.no_figures, progress=live, run_name=name,
                              sensitivity=not args.no_sensitivity, **loud)
    except KeyboardInterrupt as exc:
        print(f"climbopt: {exc or 'interrupted'}; the run is recorded as killed",
              file=sys.stderr)
        return 3
    finally:
        if live is not None:
            live.close()
    if args.multistart is not None:
        import json

        ms = folder / "multistart" / "multistart.json"
        if ms.is_file():
            print("multistart    (each guess solved cold; the run below is warm-started "
                  "from the best)")
            for line in table(json.loads(ms.read_text())["rows"], folder / "multistart"):
                print("  " + line)
    from climbopt.console import print_summary

    print_summary(sol.summary, folder)
    for err in sol.summary.get("write_errors", []):
        print(f"climbopt: error: not written: {err}", file=sys.stderr)
    code = exit_code(sol.summary.get("status", "failed"))
    return 3 if code == 0 and sol.summary.get("write_errors") else code


def _sweep(args) -> int:
    from climbopt.problem.spec import read_toml
    from climbopt.studies.executor import default_workers
    from climbopt.studies.sweep import check_sweep_out, default_sweep_out, exit_code, run_sweep
    from climbopt.studies.sweep_plan import plan

    if args.jobs is not None and args.jobs < 1:
        raise SpecError("--jobs", f"must be >= 1; got {args.jobs}")
    jobs = args.jobs or default_workers()
    pl = plan(read_toml(args.spec), args.overrides, workers=jobs)
    if args.resume and args.out is None:
        raise SpecError("--resume", "needs --out, the folder of the sweep to finish")
    out = check_sweep_out(args.out if args.out is not None else
                          default_sweep_out(pl.points[0].spec), args.resume)
    executor = None
    if args.scheduler:  # Dask: chains follow the cluster's workers (docs/cluster.md)
        from climbopt.studies.executor import DaskExecutor

        executor = DaskExecutor(args.scheduler, jobs=args.jobs)
        jobs = executor.workers
        out = out.resolve()  # workers write the point folders: one absolute, shared path
        try:
            pl = plan(read_toml(args.spec), args.overrides, workers=jobs)
            for p in pl.points:
                executor.check_args(p.spec, label=f"sweep point {p.index}")
        except BaseException:
            executor.shutdown(cancel=True)
            raise
    print(f"sweep: {len(pl.points)} points over {', '.join(pl.axes)} ({pl.mode}; "
          f"continuation {'on' if pl.continuation else 'off'}), {jobs} workers"
          + (f" on Dask ({args.scheduler})" if executor else ""), file=sys.stderr)
    try:
        rows, folder = run_sweep(pl, out, jobs=jobs, track=not args.no_track,
                                 resume=args.resume, executor=executor)
    except KeyboardInterrupt:
        print("climbopt: interrupted; unfinished points are recorded as killed", file=sys.stderr)
        return 3
    finally:
        if executor is not None:
            executor.shutdown()
    axes = list(pl.axes)
    from climbopt.labels import metric_label

    print("  ".join(f"{a:>18}" for a in axes) + f"  {'status':>14}  "
          f"{metric_label(pl.metric):>10}  iter")
    for r in rows:
        m = r.get(pl.metric) if r["status"] == "optimal" else None  # no value: not a solution
        ms = f"{m:10.4g}" if isinstance(m, (int, float)) else f"{'':>10}"
        print("  ".join(f"{r[a]!s:>18}" for a in axes) + f"  {r['status']:>14}  {ms}  "
              f"{r.get('iterations', '')}")
    print(f"saved         {folder / 'sweep.csv'}")
    return exit_code(rows)


if __name__ == "__main__":
    raise SystemExit(main())
