"""Optional compiled path with numba (the ``xlsim[fast]`` extra): the fused per-second loop and
the compiled battery recursion, both the physics functions themselves compiled.

The numpy path (:func:`xlsim.runs.simulate.per_second` and the fixed-point battery
:func:`xlsim.physics.battery.simulate_battery`) is the default and needs nothing more than numpy.
When numba is installed, a run can instead go through :func:`xlsim.runs.fused.run_variants`,
one loop over variants and seconds calling the functions of paper 2.1-2.5 on each second's floats
(one gear; a gearbox keeps numpy's per-second chain with the compiled battery loop
:func:`xlsim.physics.battery.sequential_battery`). Same numbers to rounding: the tests ask 1e-12
relative.

Policy (start-up time matters: ``import numba`` alone costs 0.3-0.6 s):

* importing xlsim, or this module, never imports numba; :func:`available` only looks whether it
  could be imported. The kernels are compiled on first use, with ``cache=True``, so a second
  process loads them from numba's cache (``__pycache__`` beside this file, or numba's user cache
  where that is not writable) instead of compiling again;
* the batch engine (:func:`xlsim.runs.batch.run_batch`, :func:`xlsim.runs.batch.summaries`, Monte Carlo)
  uses the kernels by default when :func:`available`; ``enable(False)`` turns that off;
* a single run (:func:`xlsim.runs.simulate.simulate`, the CLI's ``run`` and ``compute``) uses them only
  after :func:`enable` (or with ``XLSIM_JIT=1`` in the environment): a single UDDS run gains less
  than the import of numba costs. Its summary then comes from the loop's totals and its
  per-second table is made when first read (:func:`xlsim.runs.fused.summary_run`,
  :class:`xlsim.runs.fused.LazyColumns`);
* ``XLSIM_JIT=0`` in the environment turns the compiled path off everywhere (the numpy path is then
  exactly what it is without numba).

What is compiled is the physics modules' own code, not a copy of it (:func:`compiled`): a loop
and every function of xlsim.physics it calls, directly or as ``road_load.f(...)``, each given to
``numba.njit`` as it stands and inlined into the loop. In the compiled functions ``np`` is
numpy with two functions made scalar-aware (:func:`_numpy_for_scalars`: ``np.where`` and
``np.asarray(x, dtype=float)`` of floats are floats), so a function written once for arrays
also compiles for one second. The first call compiles (about 5 s of CPU for the fused loop) and
stores the machine code in numba's cache; the cache's names carry a digest of the physics
sources (:func:`_source_digest`), so an edited source is compiled afresh, never loaded stale.
"""

from __future__ import annotations

import importlib.util
import os
import types
import warnings

import numpy as np

ENV = "XLSIM_JIT"
"""Environment variable: "0" turns the compiled path off, "1" enables it for single runs too."""

_state: bool | None = None          # None: the default policy; True/False: enable() was called
_found: bool | None = None          # numba importable (find_spec, cached)
_broken: str | None = None          # why importing or compiling numba failed, once it did
_kernels = None                     # the numba module once imported
_compiled: dict = {}                # plain-Python function -> its numba dispatcher


def available() -> bool:
    """numba is importable and ``XLSIM_JIT`` is not "0" (does not import numba)."""
    global _found
    if os.environ.get(ENV, "").strip() == "0" or _broken is not None:
        return False
    if _found is None:
        try:
            _found = importlib.util.find_spec("numba") is not None
        except (ImportError, ValueError):
            _found = False
    return _found


def enable(on: bool = True) -> bool:
    """Use the compiled battery in single runs (and batches) when ``on``; off everywhere if not.

    Returns :func:`enabled` after the change (False when numba is absent or ``XLSIM_JIT=0``).
    """
    global _state
    _state = bool(on)
    return enabled()


def enabled() -> bool:
    """Single runs use the compiled battery: :func:`enable` was called, or ``XLSIM_JIT=1``."""
    if _state is None:
        return os.environ.get(ENV, "").strip() == "1" and available()
    return _state and available()


def batch_default() -> bool:
    """The batch engine uses the compiled battery: :func:`available`, unless ``enable(False)``."""
    return _state is not False and available()


def reason() -> str:
    """Why the compiled path is off, in words ("" when it is available)."""
    if os.environ.get(ENV, "").strip() == "0":
        return f"{ENV}=0 in the environment"
    if _broken is not None:
        return _broken
    if not available():
        return "numba is not installed (pip install 'xlsim[fast]')"
    return ""


# ------------------------------------------------------------------------------------------------
# compiling the physics functions
# ------------------------------------------------------------------------------------------------

_OPTS = dict(cache=True, nogil=True, error_model="numpy")


def _njit(numba, fn, inline=False, bind=()):
    """``numba.njit`` of a physics function, the plain-Python functions of xlsim.physics that it
    calls (and those of its own module, e.g. :func:`xlsim.runs.fused.machine_speed`) compiled
    first and put in its globals (numba resolves globals when it compiles); the
    code object is the function's own, so the compiled loop is the same source. Its ``np`` is
    :func:`_numpy_for_scalars` (numpy, with ``where`` and ``asarray`` that also take scalars).
    ``bind``: ``(name, function)`` pairs put in its globals in place of what the module has
    there (one kernel per binding, e.g. :func:`xlsim.runs.fused.machine_speed_one_axis` for
    maps on one speed axis: a choice numba makes when it compiles, not every second)."""
    hit = _compiled.get((fn, inline, bind))
    if hit is not None:
        return hit
    glob = dict(fn.__globals__)
    glob.update(bind)
    if glob.get("np") is np:
        glob["np"] = _numpy_for_scalars(numba)
    names = fn.__code__.co_names  # the globals it reads and the attributes it takes
    for name in names:
        obj = glob.get(name)
        if isinstance(obj, types.FunctionType) and (
                obj.__module__.startswith("xlsim.physics.") or obj.__module__ == fn.__module__):
            if getattr(obj, "no_nrt", False):  # a loop of its own, called once (see below)
                glob[name] = _njit(numba, obj, False, bind)
            else:
                glob[name] = _njit(numba, obj, True)  # a physics function, or a loop's helper
        elif isinstance(obj, types.ModuleType) and obj.__name__.startswith("xlsim.physics."):
            # a physics module used as ``road_load.f(...)``: its functions that are named here
            view = types.ModuleType(obj.__name__)
            for attr in names:
                f = getattr(obj, attr, None)
                if isinstance(f, types.FunctionType) and f.__module__ == obj.__name__:
                    setattr(view, attr, _njit(numba, f, True))
            glob[name] = view
    clone = types.FunctionType(fn.__code__, glob, fn.__name__, fn.__defaults__, fn.__closure__)
    clone.__module__, clone.__doc__ = fn.__module__, fn.__doc__
    # numba's cache knows a function by its name and its own file's time stamp, not by the
    # functions it calls: the name carries a digest of every physics source (and of how they are
    # compiled), so editing any of them compiles afresh instead of loading a stale kernel
    bound = "".join(f"_{f.__name__}" for _, f in bind)
    clone.__qualname__ = f"{fn.__qualname__}{bound}_{_source_digest()}{'_i' if inline else ''}"
    # the functions it calls are inlined into it by numba (a call would pass its arrays with a
    # reference count each time); one function compiled on its own is a function. A loop
    # marked ``no_nrt`` (it makes no array) is compiled without numba's reference counting:
    # the arrays it hands to the functions inlined into it are then not counted each time
    # (numba counts them where an inlined function's array lives across branches of others)
    if inline:
        opts = dict(_OPTS, inline="always")
    elif getattr(fn, "no_nrt", False) and _accepts_no_nrt(numba):
        opts = dict(_OPTS, _nrt=False)
    else:
        opts = _OPTS
    _compiled[fn, inline, bind] = dispatcher = numba.njit(**opts)(clone)
    return dispatcher


def _accepts_no_nrt(numba) -> bool:
    """Whether this numba takes the private option ``_nrt`` (compile without reference
    counting): numba 0.5x-0.6x declare it on ``numba.core.cpu.CPUTargetOptions``. Without it
    (a numba that dropped or renamed it) the ``no_nrt`` loops compile as every other loop:
    the same numbers, a few per cent slower (:mod:`xlsim.runs.fused`)."""
    try:
        from numba.core import cpu
    except ImportError:
        return False
    return hasattr(getattr(cpu, "CPUTargetOptions", None), "_nrt")


_SCALAR_NP = None


def _numpy_for_scalars(numba):
    """numpy as the compiled physics functions see it: the same module, except that
    ``np.where(c, x, y)`` and ``np.asarray(x, dtype=float)`` of scalars are scalars (numba's
    own give a 0-d array, or refuse the dtype), so that each function of xlsim.physics, written
    once for numpy arrays, also compiles for the floats of one second (:mod:`xlsim.runs.fused`).
    For arrays both are numpy's (numba's implementations of them)."""
    global _SCALAR_NP
    if _SCALAR_NP is not None:
        return _SCALAR_NP
    from numba import types as nt
    from numba.extending import overload

    def where(condition, x, y):  # the Python object numba resolves; compiled: the overload below
        return np.where(condition, x, y)

    def asarray(x, dtype=None):
        return np.asarray(x, dtype=dtype)

    @overload(where)
    def _where(condition, x, y):
        if isinstance(condition, (nt.Boolean, nt.Number)):
            if any(isinstance(t, nt.Array) for t in (x, y)):
                return lambda condition, x, y: np.where(np.asarray(condition), x, y)
            return lambda condition, x, y: x if condition else y
        return lambda condition, x, y: np.where(condition, x, y)

    @overload(asarray)
    def _asarray(x, dtype=None):
        if isinstance(x, (nt.Number, nt.Boolean)):
            if dtype is None or isinstance(dtype, (nt.NoneType, nt.Omitted)):
                return lambda x, dtype=None: x
            return lambda x, dtype=None: float(x)  # dtype=float, the only one physics asks
        if isinstance(x, nt.Array) and (dtype is None or isinstance(dtype, (nt.NoneType,
                                                                             nt.Omitted))
                                        or x.dtype == nt.float64):
            return lambda x, dtype=None: x
        return None

    mod = types.ModuleType("xlsim_numpy_for_scalars")
    mod.__dict__.update({k: getattr(np, k) for k in dir(np) if not k.startswith("__")})
    mod.where, mod.asarray = where, asarray
    _SCALAR_NP = mod
    return mod


_DIGEST: str | None = None


def _source_digest() -> str:
    """A short digest of the sources of xlsim.physics and of this module (read once per
    process)."""
    global _DIGEST
    if _DIGEST is None:
        import hashlib
        import importlib

        h = hashlib.sha1(repr(sorted(_OPTS.items())).encode())
        folder = importlib.import_module("xlsim.physics").__path__[0]
        files = sorted({os.path.join(folder, n) for n in os.listdir(folder) if n.endswith(".py")}
                       | {os.path.abspath(__file__)})
        for path in files:
            with open(path, "rb") as f:
                h.update(os.path.basename(path).encode() + f.read())
        _DIGEST = h.hexdigest()[:10]
    return _DIGEST


def _compile():
    """Import numba (lazily, once). The numba module, or None if that fails."""
    global _kernels, _broken
    if _kernels is not None or _broken is not None:
        return _kernels
    try:
        import numba
    except Exception as exc:  # pragma: no cover - depends on the environment
        _broken = f"numba could not be imported: {exc}"
        warnings.warn(f"xlsim: {_broken}; using the numpy path", RuntimeWarning, stacklevel=3)
        return None
    _kernels = numba
    return _kernels


def compiled(fn, bind=()):
    """The numba dispatcher of a physics function (``cache=True``), compiled with the functions
    it calls, e.g. :func:`xlsim.physics.battery.sequential_battery`; None if numba cannot be
    loaded. ``bind``: globals of the function replaced in the compiled one (see :func:`_njit`).
    A function with the attribute ``no_nrt`` set (a loop that makes no array:
    :func:`xlsim.runs.fused.run_one`, :func:`xlsim.runs.fused.run_interleaved`) is compiled
    without numba's reference counting, and called, not inlined, by the functions that name it
    (with the same ``bind``)."""
    numba = _compile()
    if numba is None:
        return None
    return _njit(numba, fn, bind=tuple(bind))


def entry_point(dispatcher, args):
    """The compiled function of ``dispatcher`` for the types of ``args`` (compiled, or loaded
    from numba's cache, now), to be called with arguments of exactly these types: numba's
    dispatcher resolves the type of every argument on each call (about 60 ns each), which a
    caller that keeps its arguments (:func:`xlsim.runs.fused.summary_run`) need not repeat.
    The dispatcher itself where that fails."""
    numba = _compile()
    if numba is None:
        return dispatcher
    try:
        return dispatcher.compile(tuple(numba.typeof(a) for a in args))
    except Exception:  # pragma: no cover - numba's internals; the dispatcher does the same
        return dispatcher


def readonly(x, dtype=np.float64):
    """A C-contiguous, read-only view (so that every call has the same numba signature: one
    compilation, one cache entry, whether the caller's array was writable or not)."""
    x = np.ascontiguousarray(x, dtype=dtype).view()
    x.flags.writeable = False
    return x


def in_use() -> bool:
    """Single runs of this process use the compiled path: enabled and numba loaded (the
    CLI's note "compiled path in use"). Does not import numba."""
    return _kernels is not None and enabled()
