"""The CSV files of a run (``episodes.csv``, ``summary.csv``, a trace) read column by column
into numpy arrays of each column's documented type, whatever the cells hold (a mode named
``"1"`` or ``"true"`` stays a str):

- ``str`` columns (names: ``mode``, ``outcome``, ``scope``, ``phase``, ``contact``): str;
- ``float`` columns: float64, NaN where a cell is empty;
- ``int`` columns (counts: ``seed``, ``ticks``, ``n``…): int64;
- ``bool`` columns (flags: ``success``, ``two_stage``…): bool;
- the columns only some episodes fill (``icp_iterations``, ``pf_reseeded``: some modes';
  ``latency``, ``frames_delivered``, ``frames_dropped``: a camera stream's): always
  ``numpy.ma.MaskedArray`` of int64, bool or str, masked where the cell is empty.

Each column is parsed into a typed buffer as the rows are read, and the array is that
buffer's memory, so loading holds little more than the final arrays (no list of rows).
"""

import array
import csv
import itertools
import math

import numpy as np

STR, FLOAT, INT, BOOL = "str", "float", "int", "bool"

#: The columns of ``episodes.csv`` and their types.
EPISODE_COLUMNS = {
    "mode": STR,
    "shift_cm": FLOAT,
    "lag_ms": FLOAT,
    "latency": STR,
    "period_ms": FLOAT,
    "updates": STR,
    "drop_prob": FLOAT,
    "hold_prob": FLOAT,
    "speed_cm_s": FLOAT,
    "seed": INT,
    "success": BOOL,
    "outcome": STR,
    "retarget_latency_ms": FLOAT,
    "retarget_compute_ms": FLOAT,
    "ee_travel_m": FLOAT,
    "final_error_m": FLOAT,
    "two_stage": BOOL,
    "guard_rejected": BOOL,
    "icp_fitness": FLOAT,
    "icp_rmse_m": FLOAT,
    "icp_iterations": INT,
    "pf_ess": FLOAT,
    "pf_reseeded": BOOL,
    "fresh_points": INT,
    "ticks": INT,
    "side_contact": BOOL,
    "premature_closure": BOOL,
    "landed_on_top": BOOL,
    "push_total_m": FLOAT,
    "cube_x0_m": FLOAT,
    "cube_y0_m": FLOAT,
    "shift_dir_rad": FLOAT,
    "frames_delivered": INT,
    "frames_dropped": INT,
    "frame_latency_ms_mean": FLOAT,
    "frame_latency_ms_max": FLOAT,
    "frame_age_ms_mean": FLOAT,
    "updates_applied": INT,
    "conveyor_dir_rad": FLOAT,
    "contact_dx_mm": FLOAT,
    "contact_dy_mm": FLOAT,
    "contact_offset_mm": FLOAT,
}

#: The int, bool and str columns of ``episodes.csv`` that only some episodes fill (masked
#: arrays): some modes' (ICP, the particle filter) and a camera stream's.
OPTIONAL = frozenset(
    {"icp_iterations", "pf_reseeded", "latency", "frames_delivered", "frames_dropped"}
)

#: The columns of ``summary.csv`` (besides one ``n_<outcome>`` count per outcome).
SUMMARY_COLUMNS = {
    "scope": STR,
    "mode": STR,
    "shift_cm": FLOAT,
    "lag_ms": FLOAT,
    "n": INT,
    "successes": INT,
    "success_rate": FLOAT,
    "ci_low": FLOAT,
    "ci_high": FLOAT,
    "latency_mean_ms": FLOAT,
    "latency_std_ms": FLOAT,
    "compute_mean_ms": FLOAT,
    "ee_travel_mean_m": FLOAT,
}

#: The columns of a trace (``run_episode``'s ``trace``) that are not floats.
TRACE_COLUMNS = {"phase": STR, "contact": STR, "tick": INT}


def summary_type(name):
    """The type of ``summary.csv``'s column ``name``."""
    return INT if name.startswith("n_") else SUMMARY_COLUMNS.get(name)


def trace_type(name):
    """The type of a trace's column ``name``."""
    return TRACE_COLUMNS.get(name, FLOAT)


def _column(kind, optional):
    """An (append, finish) pair: ``append(cell)`` parses one cell into the column's buffer,
    ``finish()`` returns its numpy array."""
    if kind == FLOAT:
        floats = array.array("d")
        return (
            lambda c: floats.append(float(c) if c else math.nan),
            lambda: _array(floats, np.float64),
        )
    if kind == STR:
        # One str object per distinct name: a million rows of five modes hold five strs.
        cells, seen = [], {}

        def finish_str():
            a = np.array(cells, dtype=str)
            return np.ma.MaskedArray(a, mask=a == "") if optional else a

        return lambda c: cells.append(seen.setdefault(c, c)), finish_str
    buf = array.array("q") if kind == INT else bytearray()
    mask = bytearray()
    parse = int if kind == INT else _flag

    def append(c):
        if c:
            buf.append(parse(c))
        elif not optional:
            raise ValueError("an empty cell")
        else:
            buf.append(0)
        if optional:
            mask.append(not c)

    def finish():
        a = _array(buf, np.int64 if kind == INT else np.bool_)
        return np.ma.MaskedArray(a, mask=_array(mask, np.bool_)) if optional else a

    return append, finish


def _array(buf, dtype):
    """The numpy array over the memory of ``buf`` (an ``array.array`` or a ``bytearray``),
    without a copy."""
    return np.frombuffer(buf, dtype) if len(buf) else np.empty(0, dtype)


def _flag(cell):
    if cell == "true":
        return 1
    if cell == "false":
        return 0
    raise ValueError(f"{cell!r} is neither true nor false")


def _guess(cell):
    """The type of a column none of the schemas knows, from its first cell: float if it
    parses as one (or is empty), else str."""
    try:
        float(cell or 0)
        return FLOAT
    except ValueError:
        return STR


def read_columns(path, type_of, optional=frozenset()):
    """The CSV file at ``path`` as a dict from each column to a numpy array of the type
    ``type_of(name)`` gives it (see the module's doc); a column it does not know is float
    if its first row parses as one, else str."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader, [])
        first = next(reader, None)
        firsts = (first or []) + [""] * len(header)
        kinds = [type_of(n) or _guess(firsts[j]) for j, n in enumerate(header)]
        columns = [_column(k, n in optional) for k, n in zip(kinds, header)]
        appends = [c[0] for c in columns]
        rows = reader if first is None else itertools.chain([first], reader)
        for line, row in enumerate(rows, start=2):
            if not row:
                continue
            if len(row) != len(header):
                raise ValueError(
                    f"{path}: row {line} has {len(row)} cells, the header {len(header)}"
                )
            for j, (append, cell) in enumerate(zip(appends, row)):
                try:
                    append(cell)
                except ValueError as e:
                    raise ValueError(
                        f"{path}: row {line}, column {header[j]} ({kinds[j]}): {e}"
                    ) from None
    return {n: c[1]() for n, c in zip(header, columns)}


def scalar(a, i):
    """Entry ``i`` of a column as a Python value; ``None`` where a masked column is empty."""
    v = a[i]
    if v is np.ma.masked:
        return None
    return v.item()


def to_pandas_column(pd, a):
    """A column for a pandas DataFrame: a masked int, bool or str column as pandas' nullable
    ``Int64``, ``boolean`` or ``string`` (``<NA>`` where empty), the others as they are."""
    if not isinstance(a, np.ma.MaskedArray):
        return a
    mask = np.ma.getmaskarray(a).copy()
    if a.dtype.kind == "b":
        return pd.arrays.BooleanArray(np.ma.getdata(a).copy(), mask)
    if a.dtype.kind == "U":
        cells = np.ma.getdata(a).astype(object)
        cells[mask] = None
        return pd.array(cells, dtype="string")
    return pd.arrays.IntegerArray(np.ma.getdata(a).astype(np.int64), mask)
