"""``python -m maplang model.py [options]``: run a model file.

``python -m maplang model.py --help`` lists the model's parameters (name, default, unit,
allowed range or choices, help).

Exit status and messages (one contract for every model):

* 0: done.
* 1: the model or a sample raised an error that is not a bad input (a bug): one line naming
  the exception and where it was raised; ``--debug`` prints the traceback.
* 2: a bad input or environment: options, parameters, case file, a raster, a grid, a CRS,
  run state, an output that cannot be written (disk full, permission). One or two lines
  ``maplang: error: ...`` naming the input and what to do; no traceback (``--debug`` shows it).
* 3: a Monte Carlo finished with failed samples (``--on-error continue``).
* 130: interrupted (Ctrl-C); what finished is kept for ``--resume``.

Warnings (e.g. a raster without a CRS) are printed as ``maplang: warning: ...``.
"""

from __future__ import annotations

import argparse
import inspect
import logging
import os
import sys
import traceback
import warnings

USAGE = (
    "python -m maplang MODEL.py [--steps N] [--samples N] [--seed S] [--workers N] "
    "[--executor {serial,processes,dask}] [--scheduler ADDRESS] [--out DIR] "
    "[--set NAME=VALUE ...] [--config CASE.toml] [--resume] [--on-error {stop,continue}] "
    "[--checkpoint-every SECONDS] [--sample-reports NAMES] [--device {cpu,cuda}] [--quiet] "
    "[--debug]"
)


def build_parser() -> argparse.ArgumentParser:
    """The command line's argument parser (options in ``python -m maplang --help``).

    Returns
    -------
    argparse.ArgumentParser

    Examples
    --------
    >>> args = build_parser().parse_args(["model.py", "--set", "xi=300", "--samples", "10"])
    >>> args.set, args.samples
    (['xi=300'], 10)
    """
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
    p.add_argument(
        "--device",
        choices=("cpu", "cuda"),
        help="where the @fused kernels of the model run (default cpu; cuda: a CUDA GPU through "
        "numba.cuda, or Numba's simulator with NUMBA_ENABLE_CUDASIM=1)",
    )
    p.add_argument("--quiet", action="store_true", default=None, help="no progress bars")
    p.add_argument(
        "--debug",
        action="store_true",
        help="print the Python traceback of an error (also of failed samples)",
    )
    return p


def parameter_help(cls) -> str:
    """The ``--help`` table of a model class's Parameters.

    Parameters
    ----------
    cls : type
        A model class.

    Returns
    -------
    str
        The model's first docstring line, its framework classes, and one row per Parameter:
        name, default, unit, range/choices (or the kind's form), help.

    Examples
    --------
    >>> from maplang import Parameter, StaticModel
    >>> class M(StaticModel):
    ...     '''Demo model.'''
    ...     xi = Parameter(250.0, unit="m/s2", range=(0.0, None), help="turbulence")
    ...     def initial(self):
    ...         pass
    >>> print(parameter_help(M))
    model M: Demo model.
      (StaticModel)
    <BLANKLINE>
    model parameters (--set NAME=VALUE, or [parameters] in --config):
      name  default  unit  range/choices  help
      xi    250.0    m/s2  [0, inf)       turbulence
    """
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


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings as one line ``maplang: warning: ...`` (no source line)."""
    name = "warning" if category is UserWarning else category.__name__
    print(f"maplang: {name}: {message}", file=sys.stderr if file is None else file)


def describe(exc: BaseException) -> str:
    """The one/two-line message of an input or environment error.

    Parameters
    ----------
    exc : BaseException
        The error.

    Returns
    -------
    str
        For a bare OSError the file, then what the system said (with a hint for common
        errors); otherwise the error's text.

    Examples
    --------
    >>> describe(FileNotFoundError(2, "No such file or directory", "dem.tif"))
    'dem.tif: No such file or directory'
    """
    if isinstance(exc, OSError) and not _is_maplang_error(exc) and exc.strerror:
        # a bare OSError: name the file, then what the system said
        where = exc.filename if exc.filename is not None else ""
        if exc.filename2 is not None:
            where = f"{where} -> {exc.filename2}"
        what = exc.strerror
        hint = _OS_HINTS.get(exc.errno, "")
        return f"{where}: {what}{hint}" if where else f"{what}{hint}"
    text = str(exc).strip() or type(exc).__name__
    return text


def _is_maplang_error(exc) -> bool:
    from .errors import InputError

    return isinstance(exc, InputError)


_OS_HINTS = {
    28: " (the disk is full: free space or give another --out)",
    13: " (no permission: give an --out folder you can write)",
    30: " (read-only file system: give another --out)",
    20: " (a path component is a file, not a folder)",
    21: " (is a folder, expected a file)",
}


def _where(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    if not tb:
        return ""
    f = tb[-1]
    return f" (at {os.path.basename(f.filename)}:{f.lineno})"


def main(argv=None) -> int:
    """Run ``python -m maplang`` with ``argv`` (see the module doc for the exit status).

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: 0 done, 1 a bug, 2 a bad input, 3 failed samples, 130 interrupted.

    Examples
    --------
    >>> main(["no_such_model.py"])  # the message goes to stderr
    2
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    rio_log = logging.getLogger("rasterio")
    if not args.debug and not rio_log.handlers:
        # GDAL's messages reach us as exceptions; without a handler logging would print them
        rio_log.addHandler(logging.NullHandler())
    old_debug = os.environ.get("MAPLANG_DEBUG")
    if args.debug:
        os.environ["MAPLANG_DEBUG"] = "1"  # the Monte Carlo then prints sample tracebacks
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            return _main(parser, args)
    finally:
        if old_debug is None:
            os.environ.pop("MAPLANG_DEBUG", None)
        else:
            os.environ["MAPLANG_DEBUG"] = old_debug


def _main(parser, args) -> int:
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
    from maplang.framework.runner import RunOptions, run_model

    if args.device is not None:
        from maplang.compile import set_device

        if args.device == "cuda":
            from numba import cuda

            if not cuda.is_available():
                print(
                    "maplang: error: --device cuda: numba.cuda finds no usable CUDA GPU "
                    "(use --device cpu, or NUMBA_ENABLE_CUDASIM=1 for the simulator)",
                    file=sys.stderr,
                )
                return 2
        set_device(args.device)
        os.environ["MAPLANG_DEVICE"] = args.device  # worker processes inherit it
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
    from .errors import InputError

    try:
        return run_model(args.model, opts)
    except SampleError as exc:
        # the sample's traceback was printed with its failure under --debug
        print(f"maplang: {'error: ' if exc.input_error else ''}{exc}", file=sys.stderr)
        return 2 if exc.input_error else 1
    except KeyboardInterrupt:
        print("maplang: interrupted; what finished is kept (rerun with --resume)", file=sys.stderr)
        return 130
    except (InputError, FrameworkError, OSError) as exc:
        # bad input or environment: the message names the input; no traceback
        if args.debug:
            traceback.print_exc()
        print(f"maplang: error: {describe(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:
        if args.debug:
            traceback.print_exc()
        print(
            f"maplang: the model raised {type(exc).__name__}: {describe(exc)}{_where(exc)}\n"
            f"maplang: rerun with --debug for the traceback",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
