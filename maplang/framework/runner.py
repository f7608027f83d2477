"""Run a model file: load its model class, resolve parameters from ``--config``/``--set``, and
drive the right framework (what ``python -m maplang model.py`` does).

A case file (``--config case.toml``, read with :mod:`tomllib`) may hold::

    [run]                     # defaults for the command-line options
    steps = 200               # --steps        samples = 100        # --samples
    seed = 1                  # --seed         workers = 2          # --workers
    batch = 64                # --batch
    executor = "processes"    # --executor     scheduler = "tcp://host:8786"
    out = "out/case1"         # --out          on_error = "continue"
    checkpoint_every = 30.0   # seconds        sample_reports = ["hmax"]
    crs = "EPSG:32643"        # CRS of input rasters that have none (else: a warning)
    elevation_range = [-500.0, 9000.0]   # plausible DEM values (m) of elevation inputs

    [parameters]              # values of declared Parameters (top-level keys work too)
    xi = 300.0

    [uncertain]               # Monte Carlo: parameters drawn by Latin hypercube
    delta = { dist = "truncnormal", mean = 30.0, sd = 3.0, min = 20.0, max = 40.0 }

``crs`` and ``elevation_range`` can also be given as ``--set crs=EPSG:32643`` and
``--set elevation_range=-500,9000`` when the model has no Parameter of that name.
``--workers`` above the number of CPUs of this machine is lowered to it with a warning (the
samples are CPU-bound), except for a Dask cluster given by ``--scheduler``.

When a run fails (any error but Ctrl-C) the output files it wrote are removed (those the
atomic writer installed, and files new in ``OUT`` since the start), except the Monte Carlo run
state (``OUT/.maplang``) and sample folders that ``--resume`` needs, and ``OUT/run.json`` is
marked ``"status": "failed"`` with the error. A run that fails on its inputs (exit status 2)
before it wrote anything leaves nothing: no ``run.json``, and no ``OUT`` folder it created.

Precedence: class default < case file < ``--set``; command-line options < ... > ``[run]``:
an option given on the command line wins over ``[run]``. A parameter given a value (in
``[parameters]`` or by ``--set``) is fixed even when the class declares it uncertain; naming a
parameter in both ``[parameters]`` and ``[uncertain]`` is an error. Relative paths in
parameter values are read relative to the current directory.

A MonteCarloModel class that sets ``samples_optional = True`` also runs deterministically:
without ``--samples`` (and without ``default_samples`` or ``[run] samples``) it runs as a plain
Static/DynamicModel (no premcloop/postmcloop; ``collect`` does nothing).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import inspect
import json
import os
import shutil
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ..atomic import recording_writes
from ..compile.api import current_device
from ..errors import InputError
from ..io import default_crs
from .base import FrameworkError, ModelBase, context
from .dynamic import DynamicFramework, DynamicModel
from .executors import EXECUTORS, cap_workers
from .montecarlo import ON_ERROR, MonteCarloFramework, MonteCarloModel
from .parameters import (
    ParameterError,
    apply_parameters,
    parameters_of,
    parse_assignments,
    resolved_values,
    unknown_parameter,
)
from .resume import atomic_write_text
from .sampling import distribution_from_spec
from .static import StaticFramework, StaticModel

__all__ = ["load_model_class", "load_case", "Case", "RunOptions", "run_model"]

_BASES = (ModelBase, StaticModel, DynamicModel, MonteCarloModel)


class ConfigError(InputError):
    """A case file or command-line option is invalid (the message names which).

    Parameters
    ----------
    message : str
        What is wrong, naming the file or option.

    Examples
    --------
    >>> isinstance(ConfigError("--workers must be >= 1, got 0"), InputError)
    True
    """


# ---------------------------------------------------------------------------------------------
# model files
# ---------------------------------------------------------------------------------------------
def _module_name(path: Path) -> str:
    digest = hashlib.sha1(str(path).encode()).hexdigest()[:10]
    stem = "".join(c if c.isalnum() else "_" for c in path.stem)
    return f"maplang_model_{stem}_{digest}"


def load_model_class(path, name: str | None = None):
    """Import model file ``path`` and return its model class.

    The class is ``name`` if given, else the module's ``MODEL`` (a class or its name), else the
    one class defined in the file that derives from StaticModel/DynamicModel/MonteCarloModel.

    Parameters
    ----------
    path : str or pathlib.Path
        The model file (``.py``).
    name : str or None
        Name of the class to use.

    Returns
    -------
    type
        The model class.

    Raises
    ------
    FileNotFoundError
        ``path`` is not a file.
    FrameworkError
        The file cannot be imported or holds no (or more than one) model class.

    Examples
    --------
    >>> load_model_class("no_such_model.py")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    FileNotFoundError: model file not found: .../no_such_model.py
    """
    path = Path(path).resolve()
    if not path.is_file():
        raise FileNotFoundError(f"model file not found: {path}")
    modname = _module_name(path)
    folder = str(path.parent)
    if folder not in sys.path:
        sys.path.insert(0, folder)
    spec = importlib.util.spec_from_file_location(modname, path)
    if spec is None or spec.loader is None:
        raise FrameworkError(f"cannot import model file {path} (is it a .py file?)")
    module = importlib.util.module_from_spec(spec)
    old = sys.modules.get(modname)
    sys.modules[modname] = module  # (re)loaded on every call: the file may have changed
    try:
        spec.loader.exec_module(module)
    except BaseException as exc:
        if old is None:
            del sys.modules[modname]
        else:
            sys.modules[modname] = old
        if isinstance(exc, SyntaxError):
            raise FrameworkError(
                f"model file {path} has a syntax error at line {exc.lineno}: {exc.msg}"
            ) from exc
        if isinstance(exc, ImportError):
            raise FrameworkError(f"model file {path} cannot import what it needs: {exc}") from exc
        raise
    choice = name or getattr(module, "MODEL", None)
    if choice is not None:
        cls = getattr(module, choice, None) if isinstance(choice, str) else choice
        if not (inspect.isclass(cls) and issubclass(cls, ModelBase)):
            raise FrameworkError(
                f"{path}: MODEL = {choice!r} is not a model class (derive it from StaticModel, "
                f"DynamicModel and/or MonteCarloModel)"
            )
        return cls
    found = [
        obj
        for obj in vars(module).values()
        if inspect.isclass(obj)
        and issubclass(obj, ModelBase)
        and obj not in _BASES
        and obj.__module__ == modname
    ]
    if not found:
        raise FrameworkError(
            f"{path} defines no model class (a class derived from StaticModel, DynamicModel "
            f"and/or MonteCarloModel)"
        )
    if len(found) > 1:
        names = ", ".join(c.__name__ for c in found)
        raise FrameworkError(
            f"{path} defines several model classes ({names}); name the one to run with "
            f"MODEL = ClassName in the file"
        )
    return found[0]


# ---------------------------------------------------------------------------------------------
# case files
# ---------------------------------------------------------------------------------------------
_RUN_KEYS = {
    "steps": int,
    "samples": int,
    "seed": int,
    "workers": int,
    "batch": int,
    "executor": str,
    "scheduler": str,
    "out": str,
    "on_error": str,
    "checkpoint_every": float,
    "sample_reports": list,
    "quiet": bool,
    "crs": str,
    "elevation_range": list,
}
#: run settings that ``--set`` may give when the model has no Parameter of that name
_RUN_SETTINGS = ("crs", "elevation_range")


@dataclass
class Case:
    """A case file's contents: ``[parameters]`` (and top-level keys), ``[uncertain]``, ``[run]``.

    Parameters
    ----------
    path : pathlib.Path or None
        The case file; None when no ``--config`` was given.
    parameters : dict
        ``{name: value}``.
    uncertain : dict
        ``{name: distribution table}``.
    run : dict
        Run settings (``samples``, ``seed``, ``workers``, ...).

    Examples
    --------
    >>> Case()
    Case(path=None, parameters={}, uncertain={}, run={})
    """

    path: Path | None = None
    parameters: dict = field(default_factory=dict)
    uncertain: dict = field(default_factory=dict)
    run: dict = field(default_factory=dict)


def load_case(path) -> Case:
    """Read a case TOML (see the module doc); ConfigError names the file and the problem.

    Parameters
    ----------
    path : str or pathlib.Path
        The case file.

    Returns
    -------
    Case

    Raises
    ------
    ConfigError
        A missing file, invalid TOML, an unknown table or ``[run]`` key, a wrong type, or a
        parameter given both a value and a distribution.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "case.toml"
    >>> _ = f.write_text("xi = 200.0\\n[run]\\nseed = 3\\n")
    >>> case = load_case(f)
    >>> case.parameters, case.run
    ({'xi': 200.0}, {'seed': 3})
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"--config: no such file: {path}")
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    case = Case(path=path)
    for key, value in data.items():
        if key == "parameters":
            if not isinstance(value, dict):
                raise ConfigError(f"{path}: [parameters] must be a table")
            case.parameters.update(value)
        elif key == "uncertain":
            if not isinstance(value, dict):
                raise ConfigError(f"{path}: [uncertain] must be a table")
            case.uncertain.update(value)
        elif key == "run":
            if not isinstance(value, dict):
                raise ConfigError(f"{path}: [run] must be a table")
            for k, v in value.items():
                if k not in _RUN_KEYS:
                    raise ConfigError(
                        f"{path}: unknown key '{k}' in [run]; known: {', '.join(_RUN_KEYS)}"
                    )
                want = _RUN_KEYS[k]
                ok = isinstance(v, want) and not (want is int and isinstance(v, bool))
                if want is float and isinstance(v, int) and not isinstance(v, bool):
                    v, ok = float(v), True
                if not ok:
                    raise ConfigError(
                        f"{path}: [run] {k} must be a {want.__name__}, got {type(v).__name__} {v!r}"
                    )
                case.run[k] = v
        elif isinstance(value, dict):
            raise ConfigError(
                f"{path}: unknown table [{key}]; expected [run], [parameters] or [uncertain]"
            )
        else:
            case.parameters[key] = value
    both = set(case.parameters) & set(case.uncertain)
    if both:
        raise ConfigError(
            f"{path}: {', '.join(sorted(both))} given both a value and a distribution "
            f"([parameters] and [uncertain]); keep one"
        )
    return case


# ---------------------------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------------------------
@dataclass
class RunOptions:
    """Command-line options; None means 'not given'.

    Parameters
    ----------
    steps, samples, seed, workers, batch : int or None
        ``--steps``, ``--samples``, ``--seed``, ``--workers``, ``--batch``.
    executor, scheduler, out, config, on_error : str or None
        ``--executor``, ``--scheduler``, ``--out``, ``--config``, ``--on-error``.
    set : list of str
        ``--set NAME=VALUE`` assignments.
    resume : bool
        ``--resume``.
    quiet : bool or None
        ``--quiet``.
    checkpoint_every : float or None
        ``--checkpoint-every`` (s).
    sample_reports : list or None
        Per-sample reports to keep.

    Examples
    --------
    >>> opts = RunOptions(samples=10, set=["xi=200"])
    >>> opts.samples, opts.seed, opts.set
    (10, None, ['xi=200'])
    """

    steps: int | None = None
    samples: int | None = None
    seed: int | None = None
    workers: int | None = None
    batch: int | None = None
    executor: str | None = None
    scheduler: str | None = None
    out: str | None = None
    set: list = field(default_factory=list)
    config: str | None = None
    resume: bool = False
    quiet: bool | None = None
    on_error: str | None = None
    checkpoint_every: float | None = None
    sample_reports: list | None = None


def _pick(opt, case_run, key, default=None):
    v = getattr(opt, key)
    if v is not None:
        return v
    return case_run.get(key, default)


def _positive(name, v, minimum=1):
    if v is not None and v < minimum:
        raise ConfigError(f"{name} must be >= {minimum}, got {v}")
    return v


def _cap_workers(workers, scheduler):
    """More local worker processes than CPUs only slow CPU-bound samples down."""
    if workers is not None and not scheduler:
        return cap_workers(workers, "--workers")
    return workers


def _apply_run_settings(model, run: dict) -> None:
    """``crs`` and ``elevation_range`` of [run] / --set into the model's run context."""
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    ctx = context(model)
    if "crs" in run:
        try:
            ctx.crs = CRS.from_user_input(str(run["crs"])).to_wkt()
        except CRSError as exc:
            raise ConfigError(f"crs: cannot interpret {run['crs']!r} as a CRS ({exc})") from None
    if "elevation_range" in run:
        rng = run["elevation_range"]
        if isinstance(rng, str):
            rng = rng.replace(",", " ").split()
        try:
            lo, hi = (float(v) for v in rng)
        except (TypeError, ValueError):
            raise ConfigError(
                f"elevation_range: expected two numbers LO,HI (m), got {run['elevation_range']!r}"
            ) from None
        if not lo < hi:
            raise ConfigError(f"elevation_range: LO must be below HI, got {lo:g}, {hi:g}")
        ctx.elevation_range = (lo, hi)


def prepare(model_file, opts: RunOptions):
    """Build the model instance and its framework(s) from the options; returns
    (model, framework, info) where ``info`` is what goes to OUT/run.json.

    Parameters
    ----------
    model_file : str or pathlib.Path
        The model file.
    opts : RunOptions
        The command-line options.

    Returns
    -------
    tuple
        ``(model, framework, info)``.

    Raises
    ------
    ConfigError, ParameterError
        Invalid options, case file or parameter values.

    Examples
    --------
    >>> # skipped: needs a model file and its inputs
    >>> model, framework, info = prepare("models/runout.py", RunOptions())  # doctest: +SKIP
    """
    model_file = Path(model_file)
    cls = load_model_class(model_file)
    case = load_case(opts.config) if opts.config else Case()
    run = case.run
    model = cls()
    params = parameters_of(cls)
    is_mc = issubclass(cls, MonteCarloModel)
    if (
        is_mc
        and getattr(cls, "samples_optional", False)
        and not (_pick(opts, run, "samples") or cls.default_samples)
    ):
        is_mc = False  # a model that also runs deterministically: no samples asked, plain run

    # parameters: class default < case file < --set
    set_values = parse_assignments(opts.set, "--set")
    run = dict(run)
    for name in _RUN_SETTINGS:
        if name in set_values and name not in params:
            run[name] = set_values.pop(name)
    _apply_run_settings(model, run)
    for name in set_values:
        if name not in params:
            raise unknown_parameter(name, params, "--set")
    if case.parameters:
        apply_parameters(model, case.parameters, str(case.path))
    apply_parameters(model, set_values, "--set")
    uncertain = {n: p.dist for n, p in params.items() if p.dist is not None}
    for name, spec in case.uncertain.items():
        if name not in params:
            raise unknown_parameter(name, params, f"{case.path} [uncertain]")
        try:
            uncertain[name] = distribution_from_spec(spec, name)
        except ValueError as exc:
            raise ConfigError(f"{case.path}: {exc}") from None
    for name in list(uncertain):
        if name in set_values or name in case.parameters:
            del uncertain[name]  # an explicit value fixes the parameter
    if uncertain and not is_mc:
        names = ", ".join(uncertain)
        raise ConfigError(
            f"{cls.__name__} is not a MonteCarloModel, but {names} "
            f"{'is' if len(uncertain) == 1 else 'are'} declared uncertain"
            if not issubclass(cls, MonteCarloModel)
            else f"{names} {'is' if len(uncertain) == 1 else 'are'} declared uncertain: give "
            f"--samples N for a Monte Carlo run (or fix the value with --set)"
        )

    steps = _positive("--steps", _pick(opts, run, "steps"))
    samples = _positive("--samples", _pick(opts, run, "samples"))
    seed = _positive("--seed", _pick(opts, run, "seed"), 0)
    workers = _positive("--workers", _pick(opts, run, "workers"))
    workers = _cap_workers(workers, _pick(opts, run, "scheduler"))
    batch = _positive("--batch", _pick(opts, run, "batch"))
    executor = _pick(opts, run, "executor")
    scheduler = _pick(opts, run, "scheduler")
    on_error = _pick(opts, run, "on_error", "stop")
    checkpoint_every = _pick(opts, run, "checkpoint_every", 30.0)
    sample_reports = _pick(opts, run, "sample_reports")
    quiet = bool(_pick(opts, run, "quiet", False))
    out = Path(_pick(opts, run, "out") or Path("out") / model_file.stem)
    if executor is not None and executor not in EXECUTORS:
        raise ConfigError(f"--executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    if on_error not in ON_ERROR:
        raise ConfigError(f"--on-error must be one of {', '.join(ON_ERROR)}, got {on_error!r}")
    if checkpoint_every < 0:
        raise ConfigError(f"--checkpoint-every must be >= 0 seconds, got {checkpoint_every}")

    if issubclass(cls, DynamicModel):
        steps = steps or cls.default_steps
        if not steps:
            raise ConfigError(
                f"{cls.__name__} is a DynamicModel: give --steps N (or set default_steps on "
                f"the class, or steps in [run] of the case file)"
            )
        inner = DynamicFramework(
            model, lastTimeStep=int(steps), firstTimestep=1, out=out, quiet=quiet
        )
    elif issubclass(cls, StaticModel):
        if steps is not None:
            raise ConfigError(f"{cls.__name__} is a StaticModel; --steps needs a DynamicModel")
        inner = StaticFramework(model, out=out, quiet=quiet)
    else:
        raise FrameworkError(
            f"{cls.__name__} derives only from MonteCarloModel; add StaticModel or "
            f"DynamicModel to its bases"
        )

    mc_only = {
        "--samples": samples,
        "--seed": seed,
        "--workers": workers,
        "--batch": batch,
        "--executor": executor,
        "--scheduler": scheduler,
    }
    if not is_mc:
        given = [k for k, v in mc_only.items() if v is not None] + (
            ["--resume"] if opts.resume else []
        )
        if given:
            raise ConfigError(
                f"{', '.join(given)} apply to Monte Carlo runs; {cls.__name__} is not a "
                f"MonteCarloModel"
            )
        framework = inner
    else:
        samples = samples or cls.default_samples
        if not samples:
            raise ConfigError(
                f"{cls.__name__} is a MonteCarloModel: give --samples N (or set "
                f"default_samples on the class, or samples in [run] of the case file)"
            )
        framework = MonteCarloFramework(
            inner,
            int(samples),
            seed=int(seed or 0),
            executor=executor,
            workers=int(workers or 1),
            scheduler=scheduler,
            uncertain=uncertain,
            resume=opts.resume,
            on_error=on_error,
            checkpoint_every=float(checkpoint_every),
            sample_reports=sample_reports,
            quiet=quiet,
            out=out,
            batch=batch,
        )
    from .. import __version__

    info = {
        "model": cls.__name__,
        "file": str(model_file),
        "description": (inspect.getdoc(cls) or "").splitlines()[0] if cls.__doc__ else "",
        "kind": inner.kind,
        "parameters": resolved_values(model),
        "steps": int(steps) if steps else None,
        "device": current_device(),  # where @fused kernels run (--device)
        "monte_carlo": None
        if not is_mc
        else {
            "samples": int(samples),
            "seed": int(seed or 0),
            "uncertain": {n: d.spec() for n, d in uncertain.items()},
            "executor": executor
            or ("dask" if scheduler else ("processes" if (workers or 1) > 1 else "serial")),
            "workers": int(workers or 1),
            "batch": batch,
            "on_error": on_error,
        },
        "config": str(case.path) if case.path else None,
        "set": list(opts.set or []),
        "maplang_version": __version__,
    }
    return model, framework, info


def _snapshot(out: Path) -> dict:
    """relative path -> (size, mtime_ns) of every file under ``out``."""
    files = {}
    if out.is_dir():
        for root, _dirs, names in os.walk(out):
            for n in names:
                p = Path(root) / n
                try:
                    st = p.stat()
                except OSError:  # pragma: no cover - vanished meanwhile
                    continue
                files[p.relative_to(out)] = (st.st_size, st.st_mtime_ns)
    return files


def _keep_after_failure(rel: Path, is_mc: bool) -> bool:
    top = rel.parts[0]
    return rel == Path("run.json") or top == ".maplang" or (is_mc and top.isdigit())


def remove_outputs(out: Path, before: dict, written: set, started_ns: int, is_mc: bool) -> list:
    """Delete what a failed run wrote under ``out``: the files the atomic writer installed
    (``written``) and files that did not exist before (``before``, a :func:`_snapshot`) and
    were made after ``started_ns``; never the run state a ``--resume`` needs. Returns the
    relative paths removed.

    Parameters
    ----------
    out : pathlib.Path
        The output folder.
    before : dict
        :func:`_snapshot` of ``out`` before the run.
    written : set of pathlib.Path
        Resolved paths the atomic writer installed during the run.
    started_ns : int
        Start of the run (``time.time_ns()``), minus a margin for coarse time stamps.
    is_mc : bool
        The run is a Monte Carlo (its sample folders are run state, kept).

    Returns
    -------
    list of pathlib.Path
        The removed files, relative to ``out``.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> out = pathlib.Path(tempfile.mkdtemp())
    >>> before = _snapshot(out)
    >>> _ = (out / "h_max.tif").write_text("x")
    >>> remove_outputs(out, before, set(), 0, False), list(out.iterdir())
    ([PosixPath('h_max.tif')], [])
    """
    removed = []
    for rel, (_size, mtime) in _snapshot(out).items():
        if _keep_after_failure(rel, is_mc):
            continue
        ours = (out / rel).resolve() in written or (rel not in before and mtime >= started_ns)
        if not ours:
            continue
        try:
            (out / rel).unlink()
            removed.append(rel)
        except OSError:  # pragma: no cover - e.g. permission
            pass
    for root, dirs, _names in os.walk(out, topdown=False):  # folders the run created, if empty
        for d in dirs:
            p = Path(root) / d
            rel = p.relative_to(out)
            if not any(q.is_relative_to(rel) for q in before) and not any(p.iterdir()):
                shutil.rmtree(p, ignore_errors=True)
    return removed


def _left_nothing(exc: Exception, out: Path, before: dict) -> bool:
    """Whether a run that failed with ``exc`` should leave no trace in ``out``: it failed on
    its inputs or environment (exit status 2; a missing file is an OSError) and left nothing
    but the ``run.json`` it made (no run state a ``--resume`` could use; a run that wrote
    outputs, now removed, keeps its failed ``run.json`` saying which)."""
    from .montecarlo import SampleError

    bad_input = isinstance(exc, InputError | FrameworkError | OSError) or (
        isinstance(exc, SampleError) and exc.input_error
    )
    new = set(_snapshot(out)) - set(before)
    return bad_input and Path("run.json") not in before and new <= {Path("run.json")}


def run_model(model_file, opts: RunOptions) -> int:
    """Run ``model_file`` with ``opts``; returns 0, or 3 when Monte Carlo samples failed under
    ``on_error="continue"``. Errors in the options raise ConfigError/ParameterError.

    A failed run removes the outputs it created or changed (see the module doc) and marks
    ``run.json`` failed; one that failed on its inputs before it wrote anything leaves nothing
    (no ``run.json``, and no ``--out`` folder it created). The exception propagates.

    Parameters
    ----------
    model_file : str or pathlib.Path
        The model file.
    opts : RunOptions
        The command-line options.

    Returns
    -------
    int
        Exit status: 0, or 3 when samples failed under ``on_error="continue"``.

    Examples
    --------
    >>> # skipped: runs a whole model
    >>> run_model("models/runout.py", RunOptions(out="out"))  # doctest: +SKIP
    0
    """
    model, framework, info = prepare(model_file, opts)
    out = model.out_dir
    top = out  # the outermost folder the run creates (None: --out exists)
    while not top.parent.exists():
        top = top.parent
    top = None if out.exists() else top
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is a file, not a folder; give another --out")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot create the folder: {exc.strerror}") from None
    before = _snapshot(out)
    info["started"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    info["command"] = sys.argv
    info["status"] = "running"
    atomic_write_text(out / "run.json", json.dumps(info, indent=2, default=str) + "\n")
    t0 = time.perf_counter()
    started_ns = time.time_ns() - 2_000_000_000  # file system time stamps may be coarse
    try:
        with default_crs(context(model).crs), recording_writes() as written:
            framework.run()
    except Exception as exc:
        is_mc = info["monte_carlo"] is not None
        removed = remove_outputs(out, before, written, started_ns, is_mc)
        info["status"] = "failed"
        info["error"] = f"{type(exc).__name__}: {exc}"
        info["removed_outputs"] = sorted(str(r) for r in removed)
        info["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        if not removed and _left_nothing(exc, out, before):
            (out / "run.json").unlink(missing_ok=True)
            if top is not None:  # the folders it created, if empty
                with contextlib.suppress(OSError):
                    for p in (out, *out.parents):
                        p.rmdir()
                        if p == top:
                            break
            raise
        with contextlib.suppress(OSError):  # a full disk must not hide the run's own error
            atomic_write_text(out / "run.json", json.dumps(info, indent=2, default=str) + "\n")
        raise
    info["status"] = "done"
    info["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    info["seconds"] = round(time.perf_counter() - t0, 3)
    summary = getattr(framework, "summary", None)
    if summary:
        info["monte_carlo"]["result"] = summary
    atomic_write_text(out / "run.json", json.dumps(info, indent=2, default=str) + "\n")
    if summary and summary["failed"]:
        return 3
    return 0


__all__ += ["ConfigError", "ParameterError", "prepare"]
