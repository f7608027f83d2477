"""``python -m maplang model.py [options]``: run a model file.

``python -m maplang model.py --help`` lists the model's parameters (name, default, unit,
allowed range or choices, help). Exit status: 0 done; 1 the model or a sample failed; 2 bad
options, parameters or case file; 3 a Monte Carlo finished with failed samples
(``--on-error continue``).
"""

from __future__ import annotations

import argparse
import inspect
import sys
import traceback

USAGE = (
    "python -m maplang MODEL.py [--steps N] [--samples N] [--seed S] [--workers N] "
    "[--executor {serial,processes,dask}] [--scheduler ADDRESS] [--out DIR] "
    "[--set NAME=VALUE ...] [--config CASE.toml] [--resume] [--on-error {stop,continue}] "
    "[--checkpoint-every SECONDS] [--sample-reports NAMES] [--quiet]"
)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m maplang",
        usage=USAGE,
        description="Run a maplang model file (a StaticModel, DynamicModel and/or "
        "MonteCarloModel class).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        add_help=False,
    )
    p.add_argument(
        "model",
        nargs="?",
        help="model file (.py) holding one model class, or naming it with MODEL = ClassName",
    )
    p.add_argument(
        "-h",
        "--help",
        action="store_true",
        help="show this help (with the model's parameters when MODEL.py is given) and exit",
    )
    p.add_argument(
        "--steps", type=int, help="time steps of dynamic() (default: the class's default_steps)"
    )
    p.add_argument(
        "--samples", type=int, help="Monte Carlo samples (default: the class's default_samples)"
    )
    p.add_argument(
        "--seed",
        type=int,
        help="seed of the Latin-hypercube design and per-sample generators (default 0)",
    )
    p.add_argument("--workers", type=int, help="worker processes for the samples (default 1)")
    p.add_argument(
        "--batch",
        type=int,
        metavar="B",
        help="samples per job; a batch-capable model advances them together (default: chosen "
        "from the grid size and the memory)",
    )
    p.add_argument(
        "--executor",
        choices=("serial", "processes", "dask"),
        help="where samples run (default: serial for 1 worker, processes for more, "
        "dask with --scheduler)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="Dask scheduler of an existing "
        "cluster, e.g. tcp://host:8786 (default with --executor dask: a LocalCluster)",
    )
    p.add_argument("--out", metavar="DIR", help="output folder (default out/<model file name>)")
    p.add_argument(
        "--set",
        metavar="NAME=VALUE",
        nargs="+",
        action="extend",
        default=[],
        help="set model parameters (repeatable)",
    )
    p.add_argument(
        "--config",
        metavar="CASE.toml",
        help="case file: [parameters], [uncertain] and [run] tables",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the Monte Carlo run in --out (no sample lost or counted twice)",
    )
    p.add_argument(
        "--on-error",
        choices=("stop", "continue"),
        dest="on_error",
        help="when a sample raises: stop cleanly (default) or record it as failed and go on",
    )
    p.add_argument(
        "--checkpoint-every",
        type=float,
        metavar="SECONDS",
        dest="checkpoint_every",
        help="seconds between checkpoints of the aggregates (default 30)",
    )
    p.add_argument(
        "--sample-reports",
        metavar="NAMES",
        dest="sample_reports",
        help="comma-separated names of per-sample report()s to keep ('' for none; default all)",
    )
    p.add_argument("--quiet", action="store_true", default=None, help="no progress bars")
    return p


def parameter_help(cls) -> str:
    """The ``--help`` table of a model class's Parameters."""
    from maplang.framework.parameters import parameters_of

    params = parameters_of(cls)
    doc = (inspect.getdoc(cls) or "").strip()
    lines = [f"model {cls.__name__}" + (f": {doc.splitlines()[0]}" if doc else "")]
    kind = [
        b.__name__
        for b in cls.__mro__
        if b.__name__ in ("StaticModel", "DynamicModel", "MonteCarloModel")
    ]
    lines.append(f"  ({', '.join(kind)})")
    steps = getattr(cls, "default_steps", None)
    samples = getattr(cls, "default_samples", None)
    if steps:
        lines.append(f"  default --steps {steps}")
    if samples:
        lines.append(f"  default --samples {samples}")
    if not params:
        lines.append("\nmodel parameters: none declared")
        return "\n".join(lines)
    rows = [("name", "default", "unit", "range/choices", "help")]
    for name, p in params.items():
        allowed = p.describe_range()
        if p.choices is not None:
            allowed = "|".join(str(c) for c in p.choices)
        text = p.help
        if p.dist is not None:
            text += f" [uncertain: {p.dist!r}]"
        rows.append((name, repr(p.default), p.unit or "", allowed, text))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines.append("\nmodel parameters (--set NAME=VALUE, or [parameters] in --config):")
    for r in rows:
        lines.append(
            "  " + "  ".join(c.ljust(w) for c, w in zip(r[:4], widths, strict=True)) + "  " + r[4]
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.help or not args.model:
        parser.print_help()
        if args.model:
            from maplang.framework.runner import load_model_class

            try:
                cls = load_model_class(args.model)
            except Exception as exc:
                print(f"\nmaplang: cannot load {args.model}: {exc}", file=sys.stderr)
                return 2
            print("\n" + parameter_help(cls))
        return 0 if args.help else 2

    from maplang.framework.base import FrameworkError
    from maplang.framework.montecarlo import SampleError
    from maplang.framework.parameters import ParameterError
    from maplang.framework.runner import ConfigError, RunOptions, run_model

    reports = None
    if args.sample_reports is not None:
        reports = [s.strip() for s in args.sample_reports.split(",") if s.strip()]
    opts = RunOptions(
        steps=args.steps,
        samples=args.samples,
        seed=args.seed,
        workers=args.workers,
        batch=args.batch,
        executor=args.executor,
        scheduler=args.scheduler,
        out=args.out,
        set=args.set,
        config=args.config,
        resume=args.resume,
        quiet=args.quiet,
        on_error=args.on_error,
        checkpoint_every=args.checkpoint_every,
        sample_reports=reports,
    )
    try:
        return run_model(args.model, opts)
    except (ParameterError, ConfigError, FrameworkError, FileNotFoundError) as exc:
        print(f"maplang: error: {exc}", file=sys.stderr)
        return 2
    except SampleError as exc:
        print(f"maplang: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("maplang: interrupted; what finished is kept (rerun with --resume)", file=sys.stderr)
        return 130
    except Exception:
        traceback.print_exc()
        print("maplang: the model raised an exception (traceback above)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
