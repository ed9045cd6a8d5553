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

The kernels hold only the battery recursion and the bilinear, clamped lookup of the voltage-drop
table; every other equation stays in the physics modules (numpy).
"""

from __future__ import annotations

import importlib.util
import os
import warnings

import numpy as np

ENV = "XLSIM_JIT"
"""Environment variable: "0" turns the compiled path off, "1" enables it for single runs too."""

_state: bool | None = None          # None: the default policy; True/False: enable() was called
_found: bool | None = None          # numba importable (find_spec, cached)
_broken: str | None = None          # why importing or compiling numba failed, once it did
_kernels = None                     # (trace, totals, bilinear_cells) kernels once compiled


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
# the kernels, as plain Python (compiled by numba in _compile; never called uncompiled by xlsim)
# ------------------------------------------------------------------------------------------------

def _axis_cell(axis, x):
    """Lower grid index and fraction of ``x`` on a strictly increasing ``axis``, clamped.

    As :func:`xlsim.physics.maps.axis_cell` (Excel's MATCH type 1): x is clamped to
    [axis_0, axis_{n-1}]; i = (number of axis points <= x) - 1, limited to n - 2;
    f = (x - axis_i) / (axis_{i+1} - axis_i). Units those of the axis; f dimensionless.
    """
    n = axis.shape[0]
    lo = axis[0]
    hi = axis[n - 1]
    xc = x
    if xc < lo:
        xc = lo
    if xc > hi:
        xc = hi
    if xc != xc:  # NaN: numpy's searchsorted puts it after every point
        i = n - 2
    else:
        a, b = 0, n  # upper bound: the first index with axis[k] > xc
        while a < b:
            m = (a + b) >> 1
            if axis[m] <= xc:
                a = m + 1
            else:
                b = m
        i = a - 1
        if i > n - 2:
            i = n - 2
    x0 = axis[i]
    return i, (xc - x0) / (axis[i + 1] - x0)


def _voltage_drop(power_axis, soc_axis, table, abs_power_W, soc):
    """Step 2: dV(|P|, SOC), V, bilinear in the table (rows |P| in W, columns SOC), clamped.

    The order of :func:`xlsim.physics.maps.bilinear`: z0 = z00 + f_c (z01 - z00),
    z1 = z10 + f_c (z11 - z10), dV = z0 + f_r (z1 - z0).
    """
    i, fr = _axis_cell(power_axis, abs_power_W)
    j, fc = _axis_cell(soc_axis, soc)
    z00 = table[i, j]
    z01 = table[i, j + 1]
    z10 = table[i + 1, j]
    z11 = table[i + 1, j + 1]
    z0 = z00 + fc * (z01 - z00)
    z1 = z10 + fc * (z11 - z10)
    return z0 + fr * (z1 - z0)


def _battery_trace(power_W, power_axis, soc_axis, table, nominal_voltage_V, capacity_Ah,
                   soc_initial, soc_min):
    """The battery through one cycle, second after second (paper 2.5 steps 1-9), 1-D.

    Input: P_i (W, positive on discharge: step 1, computed by the caller as ED_m - E_regen + P_aux),
    the voltage-drop table (axes |P| in W and SOC as a fraction, values in V), V_nominal (V),
    Q_0 (Ah), SOC_0 and SOC_min = 1 - DOD (fractions). For each second i, with Q_0' = SOC_0 Q_0 at
    the start:

    1. P_i, W (given);
    2. dV_i = dV(|P_i|, SOC_i), V (bilinear, clamped: :func:`_voltage_drop`);
    3. V_i = V_nominal - sign(P_i) dV_i, V;
    4. A_i = P_i / V_i, A;
    5. dQ_i = A_i * 1 s / 3600 s/h, Ah;
    6. Q_end = Q_i - dQ_i, Ah;
    7. SOC_end = Q_end / Q_0;
    8. if SOC_end < SOC_min: one stationary recharge (recharge_i = 1), Q_{i+1} = SOC_0 Q_0;
       otherwise Q_{i+1} = Q_end;
    9. SOC_{i+1} = Q_{i+1} / Q_0, and repeat.

    Returns the arrays of :class:`xlsim.physics.battery.BatteryTrace`: SOC_i, Q_i (Ah), dV_i (V),
    V_i (V), A_i (A), dQ_i (Ah), SOC_end (end of second i, before a recharge), recharge_i (0/1),
    SOC_{i+1} (after a recharge).
    """
    n = power_W.shape[0]
    soc_out = np.empty(n)
    q_out = np.empty(n)
    dv_out = np.empty(n)
    v_out = np.empty(n)
    a_out = np.empty(n)
    dq_out = np.empty(n)
    eos_out = np.empty(n)
    rc_out = np.empty(n)
    next_out = np.empty(n)
    q_full = soc_initial * capacity_Ah
    q = q_full
    for i in range(n):
        p = power_W[i]                                                    # 1
        soc = q / capacity_Ah
        dv = _voltage_drop(power_axis, soc_axis, table, abs(p), soc)      # 2
        sign = 1.0 if p > 0 else (-1.0 if p < 0 else (0.0 if p == 0 else p))
        v = nominal_voltage_V - sign * dv                                 # 3
        current = p / v                                                   # 4
        dq = current / 3600.0                                             # 5
        q_end = q - dq                                                    # 6
        soc_end = q_end / capacity_Ah                                     # 7
        soc_out[i] = soc
        q_out[i] = q
        dv_out[i] = dv
        v_out[i] = v
        a_out[i] = current
        dq_out[i] = dq
        eos_out[i] = soc_end
        if soc_end < soc_min:                                             # 8
            rc_out[i] = 1.0
            next_out[i] = soc_initial
            q = q_full
        else:
            rc_out[i] = 0.0
            next_out[i] = soc_end
            q = q_end                                                     # 9
    return soc_out, q_out, dv_out, v_out, a_out, dq_out, eos_out, rc_out, next_out


INTERLEAVE = 8
"""Variants advanced together, second by second, in :func:`_battery_totals`: their recursions are
independent, so the CPU overlaps them (one variant alone is bound by the latency of its chain of
divisions; measured about x2 faster with 4 to 16)."""


def _battery_totals(power_W, power_axis, soc_axis, table, nominal_voltage_V, capacity_Ah,
                    soc_initial, soc_min, dq_out, recharges_out, soc_end_out):
    """The battery of many variants (paper 2.5 steps 1-9), 2-D: a loop over variants and time.

    ``power_W`` is (n, N), P_i of each variant in W; ``nominal_voltage_V`` (V), ``capacity_Ah``
    (Ah), ``soc_initial`` and ``soc_min`` (fractions) are (n,). Per variant, exactly the steps of
    :func:`_battery_trace`:

    1. P_i, W (given); 2. dV_i = dV(|P_i|, SOC_i), V (bilinear, clamped);
    3. V_i = V_nominal - sign(P_i) dV_i, V; 4. A_i = P_i / V_i, A; 5. dQ_i = A_i / 3600, Ah;
    6. Q_end = Q_i - dQ_i, Ah; 7. SOC_end = Q_end / Q_0;
    8. SOC_end < SOC_min: one stationary recharge, Q_{i+1} = SOC_0 Q_0 (else Q_{i+1} = Q_end);
    9. SOC_{i+1} = Q_{i+1} / Q_0, next second.

    :data:`INTERLEAVE` variants advance together (the same operations per variant, so the same
    numbers as one after the other). Writes dQ_i (Ah) into ``dq_out`` (n, N) (the caller sums it
    along time as numpy does), the number of recharges into ``recharges_out`` (n,) and SOC_end of
    the cycle (after its last second and a recharge there, as ``BatteryTrace.soc_end``) into
    ``soc_end_out`` (n,).
    """
    n, N = power_W.shape
    B = INTERLEAVE
    q = np.empty(B)
    q_full = np.empty(B)
    count = np.zeros(B, dtype=np.int64)
    last = np.empty(B)
    for r0 in range(0, n, B):
        m = min(B, n - r0)
        for k in range(m):
            q_full[k] = soc_initial[r0 + k] * capacity_Ah[r0 + k]   # Q_0' = SOC_0 Q_0
            q[k] = q_full[k]
            count[k] = 0
            last[k] = np.nan
        for i in range(N):
            for k in range(m):
                r = r0 + k
                cap = capacity_Ah[r]
                p = power_W[r, i]                                             # 1
                soc = q[k] / cap
                dv = _voltage_drop(power_axis, soc_axis, table, abs(p), soc)  # 2
                sign = 1.0 if p > 0 else (-1.0 if p < 0 else (0.0 if p == 0 else p))
                v = nominal_voltage_V[r] - sign * dv                          # 3
                current = p / v                                               # 4
                dq = current / 3600.0                                         # 5
                q_end = q[k] - dq                                             # 6
                soc_end = q_end / cap                                         # 7
                dq_out[r, i] = dq
                if soc_end < soc_min[r]:                                      # 8
                    count[k] += 1
                    last[k] = soc_initial[r]
                    q[k] = q_full[k]
                else:
                    last[k] = soc_end
                    q[k] = q_end                                              # 9
        for k in range(m):
            recharges_out[r0 + k] = count[k]
            soc_end_out[r0 + k] = last[k]


def _bilinear_cells(flat_table, ncol, i, fr, j, fc, offset, out):
    """A bilinear map lookup at known cells (paper 2.3, 2.4: machine efficiency maps), 2-D.

    ``flat_table`` is the map flattened row-major (``ncol`` columns; ``offset`` added to the flat
    index selects one of several stacked maps); ``i``, ``fr`` (row cell, fraction) and ``j``,
    ``fc`` (column cell, fraction) come from the caller's axis lookups; all five are (n, N). The
    order of :func:`xlsim.physics.maps.bilinear`: z0 = z00 + f_c (z01 - z00),
    z1 = z10 + f_c (z11 - z10), z = z0 + f_r (z1 - z0), written into ``out`` (n, N). Interpolation
    only: the physics that uses the value stays in numpy.
    """
    n, N = out.shape
    for r in range(n):
        for c in range(N):
            k = i[r, c] * ncol + j[r, c] + offset[r, c]
            z00 = flat_table[k]
            z01 = flat_table[k + 1]
            z10 = flat_table[k + ncol]
            z11 = flat_table[k + ncol + 1]
            f = fc[r, c]
            z0 = z00 + f * (z01 - z00)
            z1 = z10 + f * (z11 - z10)
            out[r, c] = z0 + fr[r, c] * (z1 - z0)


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
    g = globals()
    opts = dict(cache=True, nogil=True, error_model="numpy")
    # helpers first: the kernels resolve them as globals when they are compiled
    g["_axis_cell"] = numba.njit(inline="always", **opts)(_axis_cell)
    g["_voltage_drop"] = numba.njit(inline="always", **opts)(_voltage_drop)
    _kernels = (numba.njit(**opts)(_battery_trace), numba.njit(**opts)(_battery_totals),
                numba.njit(**opts)(_bilinear_cells))
    return _kernels


def _ro(x, dtype=np.float64):
    """A C-contiguous, read-only view (so that every call has the same numba signature: one
    compilation, one cache entry, whether the caller's array was writable or not)."""
    x = np.ascontiguousarray(x, dtype=dtype).view()
    x.flags.writeable = False
    return x


def _table_arrays(table):
    return _ro(table.power_W), _ro(table.soc), _ro(table.voltage_drop_V)


def battery_trace(power_W, table, nominal_voltage_V, capacity_Ah, soc_initial, soc_min):
    """The compiled :func:`_battery_trace` on one trace; None if numba cannot be loaded.

    ``table`` is a :class:`xlsim.physics.battery.VoltageDropTable`. Returns the nine arrays of a
    ``BatteryTrace`` (without its iteration count).
    """
    k = _compile()
    if k is None:
        return None
    p = _ro(np.reshape(power_W, -1))
    pax, sax, t = _table_arrays(table)
    return k[0](p, pax, sax, t, float(nominal_voltage_V), float(capacity_Ah), float(soc_initial),
                float(soc_min))


def battery_totals(power_W, table, nominal_voltage_V, capacity_Ah, soc_initial, soc_min):
    """The compiled :func:`_battery_totals` on (n, N) powers; None if numba cannot be loaded.

    The per-variant arguments may be scalars, (n,) or (n, 1). Returns (dQ_total (n,) Ah, summed by
    numpy along time, recharges (n,) int64, SOC_end (n,)).
    """
    k = _compile()
    if k is None:
        return None
    p = _ro(power_W)
    n = p.shape[0]
    col = lambda x: _ro(np.broadcast_to(np.asarray(x, dtype=np.float64).reshape(-1), (n,)))  # noqa
    pax, sax, t = _table_arrays(table)
    dq = np.empty(p.shape)
    recharges = np.zeros(n, dtype=np.int64)
    soc_end = np.empty(n)
    k[1](p, pax, sax, t, col(nominal_voltage_V), col(capacity_Ah), col(soc_initial),
         col(soc_min), dq, recharges, soc_end)
    return np.sum(dq, axis=1), recharges, soc_end


def bilinear_cells(flat_table, ncol, i, fr, j, fc, offset=None):
    """The compiled :func:`_bilinear_cells` (the batch's map lookup at known cells, broadcast to
    a common shape of at most two dimensions); None if numba cannot be loaded."""
    k = _compile()
    if k is None:
        return None
    args = [np.asarray(i, dtype=np.int64), np.asarray(fr, dtype=np.float64),
            np.asarray(j, dtype=np.int64), np.asarray(fc, dtype=np.float64),
            np.zeros(1, dtype=np.int64) if offset is None else np.asarray(offset, dtype=np.int64)]
    shape = np.broadcast_shapes(*(x.shape for x in args))
    if len(shape) > 2:
        return None
    shape2 = (1,) * (2 - len(shape)) + tuple(shape)
    args = [np.broadcast_to(x, shape2) for x in args]
    out = np.empty(shape2)
    k[2](_ro(flat_table), int(ncol), *args, out)
    return out.reshape(shape)


def in_use() -> bool:
    """Single runs of this process use the compiled battery: enabled and its kernels loaded (the
    CLI's note "compiled battery path in use"). Does not import numba."""
    return _kernels is not None and enabled()
