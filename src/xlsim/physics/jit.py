"""Optional compiled battery recursion (paper 2.5, steps 1-9) with numba: the ``xlsim[fast]`` extra.

The numpy path (:func:`xlsim.physics.battery.simulate_battery`, a fixed-point iteration over the
whole state-of-charge trace) is the default and needs nothing more than numpy. When numba is
installed, the recursion can instead run as a compiled loop, second after second, exactly as the
reference :func:`xlsim.physics.battery.simulate_battery_sequential` writes it (the same operations
in the same order, so the same numbers to rounding: the tests ask 1e-12 relative).

Policy (start-up time matters: ``import numba`` alone costs 0.3-0.6 s):

* importing xlsim, or this module, never imports numba; :func:`available` only looks whether it
  could be imported. The kernels are compiled on first use, with ``cache=True``, so a second
  process loads them from numba's cache (``__pycache__`` beside this file, or numba's user cache
  where that is not writable) instead of compiling again;
* the batch engine (:func:`xlsim.batch.run_batch`, :func:`xlsim.batch.summaries`, Monte Carlo)
  uses the kernels by default when :func:`available`; ``enable(False)`` turns that off;
* a single run (:func:`xlsim.simulate.simulate`, the CLI's ``run`` and ``compute``) uses them only
  after :func:`enable` (or with ``XLSIM_JIT=1`` in the environment): a single UDDS run gains less
  than the import of numba costs;
* ``XLSIM_JIT=0`` in the environment turns the compiled path off everywhere (the numpy path is then
  exactly what it is without numba).

What is compiled is the physics modules' own code, not a copy of it: the second-by-second battery
loop :func:`xlsim.physics.battery.sequential_battery` with the functions it calls (the steps of
paper 2.5 in :mod:`~xlsim.physics.battery`, the table lookup :func:`~xlsim.physics.maps.cell_of`
and :func:`~xlsim.physics.maps.bilinear_value`), each given to ``numba.njit`` as it stands
(:func:`compiled`). Every other equation runs in numpy.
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
_kernels = None                     # (sequential_battery,) once compiled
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


def _njit(numba, fn):
    """``numba.njit`` of a physics function, the plain-Python functions of xlsim.physics that it
    calls compiled first and put in its globals (numba resolves globals when it compiles); the
    code object is the function's own, so the compiled loop is the same source."""
    hit = _compiled.get(fn)
    if hit is not None:
        return hit
    glob = dict(fn.__globals__)
    for name in fn.__code__.co_names:
        obj = glob.get(name)
        if isinstance(obj, types.FunctionType) and obj.__module__.startswith("xlsim.physics."):
            glob[name] = _njit(numba, obj)
    clone = types.FunctionType(fn.__code__, glob, fn.__name__, fn.__defaults__, fn.__closure__)
    clone.__module__, clone.__qualname__, clone.__doc__ = fn.__module__, fn.__qualname__, fn.__doc__
    _compiled[fn] = dispatcher = numba.njit(**_OPTS)(clone)
    return dispatcher


def _compile():
    """Import numba and wrap the kernels (lazily, once; ``cache=True``). None if that fails."""
    global _kernels, _broken
    if _kernels is not None or _broken is not None:
        return _kernels
    try:
        import numba
    except Exception as exc:  # pragma: no cover - depends on the environment
        _broken = f"numba could not be imported: {exc}"
        warnings.warn(f"xlsim: {_broken}; using the numpy path", RuntimeWarning, stacklevel=3)
        return None
    from . import battery

    _kernels = (_njit(numba, battery.sequential_battery),)
    return _kernels


def compiled(fn):
    """The numba dispatcher of a physics function (e.g. :func:`xlsim.physics.maps.cell_of`),
    compiled with what it calls; None if numba cannot be loaded."""
    if _compile() is None:
        return None
    import numba

    return _njit(numba, fn)


def _ro(x, dtype=np.float64):
    """A C-contiguous, read-only view (so that every call has the same numba signature: one
    compilation, one cache entry, whether the caller's array was writable or not)."""
    x = np.ascontiguousarray(x, dtype=dtype).view()
    x.flags.writeable = False
    return x


def battery(power_W, table, nominal_voltage_V, capacity_Ah, soc_initial, soc_min, trace=True):
    """The compiled :func:`xlsim.physics.battery.sequential_battery`; None if numba cannot be
    loaded. ``power_W`` is (N,) or (n, N); the per-variant values scalars, (n,) or (n, 1).

    ``trace``: the nine arrays of a ``BatteryTrace`` (without its iteration count), shaped like
    ``power_W``; otherwise (dQ_total (n,) Ah, summed by numpy along time, recharges (n,) int64,
    SOC_end (n,)).
    """
    k = _compile()
    if k is None:
        return None
    shape = np.shape(power_W)
    p = _ro(np.reshape(power_W, (-1, shape[-1]) if shape else (1, 1)))
    n, N = p.shape
    col = lambda x: _ro(np.broadcast_to(np.asarray(x, dtype=np.float64).reshape(-1), (n,)))  # noqa
    dq = np.empty((n, N))
    recharges = np.zeros(n, dtype=np.int64)
    soc_end = np.empty(n)
    out = np.empty((8, n, N) if trace else (8, 0, 0))
    k[0](p, _ro(table.power_W), _ro(table.soc), _ro(table.voltage_drop_V),
         col(nominal_voltage_V), col(capacity_Ah), col(soc_initial), col(soc_min), dq,
         recharges, soc_end, out)
    if not trace:
        return np.sum(dq, axis=1), recharges, soc_end
    soc, q, dV, v, a, eos, rc, nxt = (x.reshape(shape) for x in out)
    return soc, q, dV, v, a, dq.reshape(shape), eos, rc, nxt


def battery_trace(power_W, table, nominal_voltage_V, capacity_Ah, soc_initial, soc_min):
    """:func:`battery` of one trace (``trace=True``)."""
    return battery(power_W, table, nominal_voltage_V, capacity_Ah, soc_initial, soc_min)


def battery_totals(power_W, table, nominal_voltage_V, capacity_Ah, soc_initial, soc_min):
    """:func:`battery` of (n, N) powers, totals only (``trace=False``)."""
    return battery(power_W, table, nominal_voltage_V, capacity_Ah, soc_initial, soc_min,
                   trace=False)


def in_use() -> bool:
    """Single runs of this process use the compiled battery: enabled and its kernels loaded (the
    CLI's note "compiled battery path in use"). Does not import numba."""
    return _kernels is not None and enabled()
