"""Allan-family deviations: ADEV, OADEV, MDEV, TDEV, HDEV, OHDEV, TOTDEV.

Definitions follow NIST SP 1065 (W. J. Riley, *Handbook of Frequency Stability Analysis*, 2008)
§4, written on the prefix sums ``X`` of the rate samples ``y`` (``X_0 = 0``,
``X_j = y_0 + ... + y_{j-1}``; for phase input ``X = x / tau0``), ``m = tau / tau0``:

* OADEV  ``s^2 = sum (X_{i+2m} - 2 X_{i+m} + X_i)^2 / (2 m^2 n)``,  n = M - 2m   (eq. 14)
* ADEV   the same at stride m (non-overlapping)                                   (eq. 11)
* MDEV   ``s^2 = sum (sum_{i=j}^{j+m-1} (X_{i+2m} - 2 X_{i+m} + X_i))^2 / (2 m^4 n)``,
  n = M - 3m + 1                                                                  (eq. 15)
* TDEV   ``tau * MDEV / sqrt(3)``                                                 (eq. 17)
* OHDEV  ``s^2 = sum (X_{i+3m} - 3 X_{i+2m} + 3 X_{i+m} - X_i)^2 / (6 m^2 n)``, n = M - 3m
* HDEV   the same at stride m                                                     (eq. 18-20)
* TOTDEV the OADEV sum over the record extended at both ends by reflection
  ``X*_{-j} = 2 X_0 - X_j``, ``X*_{M-1+j} = 2 X_{M-1} - X_{M-1-j}``, n = M - 2    (eq. 25)

with M phase points. Two engines compute the sums:

* power-of-two m (the octave grid): a doubling cascade of m-sample window sums
  (:func:`_cascade`): the OADEV difference at m is D_m[j+m] - D_m[j], and D_2m is one add
  away. With the compiled kernel (``_kernels.c``, see :func:`kernel`) every level is one fused
  pass over a whole-record array doubled in place, several levels per cache-sized sweep, and
  TOTDEV's prefix sums and reflected ends are compiled loops too; the columns of a multi-axis
  record run on two threads. With the numpy kernel, levels up to m = 2048 run inside
  cache-sized chunks and the levels above on the whole-record array. Memory: one array the size
  of a float64 copy of the input per cascade (D; G for MDEV/TDEV), for all columns at once or
  one column at a time; beyond ``max_memory_bytes`` for one column, the levels above the
  chunks read windows of prefix sums computed on the fly. Inside the numpy kernel's chunks the
  OADEV and MDEV sums of squares come without a difference pass:
  sum (b - a)^2 = 2 sum a^2 + 2 sum b^2 - sum (a + b)^2, where a + b is the next level of the
  cascade (computed anyway); when the terms cancel (correlated window sums, e.g. a random
  walk) the differences are formed explicitly (:func:`_oadev_by_sums`);
* any other m: cache-blocked windows of the prefix sums X, in memory or on the fly.

Either way a memory-mapped 24-hour recording streams in bounded memory. TOTDEV's reflection
reads the original samples backwards at both ends, never a 3N-point extended series.

Exactness
---------
* Float input is converted to float64 block by block and its mean (of the rate, or of the
  phase) is removed before any sum, so a DC offset does not cost precision; the window sums
  of the cascade are as small as the noise they carry (no long running sums at all).
* Integer input (raw counts) is integrated in int64; see
  :func:`bench.analysis.units.exact_sample_limit` for why wrap-around is harmless and how
  long a record stays exact. Every difference is then bit-identical for any DC offset, and so
  is every result.

Tau grids and stop ratios
-------------------------
``taus`` is ``"octave"`` (m = 1, 2, 4, ...), ``"decade"`` (m = 1, 2, 4, 10, 20, 40, ...),
``"all"`` (every m: Theta(N^2) work, opt-in), or explicit taus in seconds; ``per_decade=K``
(or ``taus="decadeK"``) gives K log-spaced m per decade. The largest m is
``N // stop_ratio`` with the Stable32 stop ratios of Riley, "The Evolution of Frequency
Stability Analysis", Table III: ADEV 5, OADEV 4, MDEV 4, TDEV 4, HDEV 5, OHDEV 4, TOTDEV 2 —
points beyond them rest on too few independent terms to be worth plotting. Requested taus
beyond the limit are dropped and listed in ``result.dropped_tau``, never returned as junk
points.
"""

from __future__ import annotations

import functools
import math
import os
import types
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bench.analysis import edf as _edf
from bench.analysis._pages import PageReleaser
from bench.analysis.units import check_integer_record
from bench.errors import AnalysisError

_compiled: types.ModuleType | None
try:  # the optional compiled levels (bench/analysis/_kernels.c), built at install when possible
    from bench.analysis import _kernels as _compiled
except ImportError:  # no C compiler at install time: the numpy implementation does it all
    _compiled = None

#: Statistics computed here.
STATISTICS: tuple[str, ...] = ("adev", "oadev", "mdev", "tdev", "hdev", "ohdev", "totdev")

#: Stable32 stop ratios (Riley, "The Evolution of Frequency Stability Analysis", Table III).
STOP_RATIOS: dict[str, int] = {
    "adev": 5, "oadev": 4, "mdev": 4, "tdev": 4, "hdev": 5, "ohdev": 4, "totdev": 2,
}

#: Tau keywords accepted by ``taus=``.
TAU_KEYWORDS: tuple[str, ...] = ("octave", "decade", "all")

#: Default memory budget for an in-memory prefix-sum array; larger inputs are streamed.
DEFAULT_MAX_MEMORY_BYTES = 256 * 1024 * 1024

# Elements per row of one kernel block (per channel): 2^15 float64 = 256 KiB, a few of which
# fit the 2 MiB L2 cache of the reference machine together with the temporaries.
_BLOCK = 1 << 15
# Samples per chunk of the cascade's cache-blocked levels, and the largest m done in chunks.
_CHUNK = 1 << 16
_SMALL_TOP = 1 << 11
# Rows per block when scanning or streaming the raw samples.
_SCAN_ROWS = 1 << 18
# Streamed prefix sums keep one carry every _STRIDE samples.
_STRIDE = 1 << 15

# Threads for the columns of a multi-axis record with the compiled kernel (see compute);
# BENCH_ALLAN_THREADS=1 runs them in order.
_THREADS = max(1, int(os.environ.get("BENCH_ALLAN_THREADS", "2") or 2))

# Largest m-related factor for which the modified deviations keep their inner sums in int64.
_INT64_LIMIT = 2**62


def _g_fits_int64(m: int, R: float) -> bool:
    """Whether the MDEV inner sums of level m (at most 2 m^2 R for increments within R of
    their centre) stay in int64 with a factor 2 of margin."""
    return 4.0 * m * m * R < _INT64_LIMIT


def _to_float64_in_place(G: NDArray[Any]) -> NDArray[np.float64]:
    """The exact int64 values of G as float64 in the same 8-byte slots, block by block."""
    f = G.view(np.float64)
    for a in range(0, G.shape[-1], _BLOCK):
        f[..., a:a + _BLOCK] = G[..., a:a + _BLOCK].astype(np.float64)
    return f


#: Names accepted by :func:`use_kernel`.
KERNELS: tuple[str, ...] = ("compiled", "numpy")
_kernel_choice = ["compiled" if _compiled is not None else "numpy"]
if os.environ.get("BENCH_ALLAN_KERNEL", "").strip().lower() == "numpy":
    _kernel_choice[0] = "numpy"


def _use_compiled() -> bool:
    return _compiled is not None and _kernel_choice[0] == "compiled"


def kernel() -> str:
    """The implementation of the octave cascade in use: "compiled" or "numpy".

    "compiled" runs each level of the in-memory octave cascade as one fused pass in C
    (``bench/analysis/_kernels.c``, built by ``pip install`` when a C compiler is present);
    "numpy" runs the same sums as cache-blocked numpy passes. Both give the same statistics to
    rounding (the test suite holds them to 1e-12 relative). Set ``BENCH_ALLAN_KERNEL=numpy`` in
    the environment, or call :func:`use_kernel`, to choose numpy.
    """
    return _kernel_choice[0]


def compiled_available() -> bool:
    """True when the compiled kernel was built and imports."""
    return _compiled is not None


def use_kernel(name: str) -> str:
    """Select the cascade implementation ("compiled" or "numpy"); returns the previous one.

    Raises
    ------
    AnalysisError
        An unknown name, or "compiled" when the compiled kernel was not built.
    """
    if name not in KERNELS:
        raise AnalysisError(f"unknown kernel {name!r}; valid: {', '.join(KERNELS)}")
    if name == "compiled" and _compiled is None:
        raise AnalysisError(
            "the compiled kernel is not built (no C compiler when the package was installed); "
            "reinstall with a C compiler present, or use the numpy kernel")
    previous = _kernel_choice[0]
    _kernel_choice[0] = name
    return previous


# ----------------------------------------------------------------------------------------------
# Results
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AllanResult:
    """One Allan-family curve of one channel.

    Attributes
    ----------
    statistic : str
        One of :data:`STATISTICS`.
    tau : ndarray
        Averaging times, s.
    dev : ndarray
        Deviation at each tau, in the unit of the rate samples (TDEV: that unit times s).
    n : ndarray
        Number of terms (squared differences) summed at each tau.
    edf : ndarray
        Equivalent degrees of freedom (Greenhall's algorithm; TOTDEV: SP 1065 §5.2.8).
    ci_low, ci_high : ndarray
        Chi-square confidence interval of ``dev`` at ``ci_level``.
    alpha : ndarray
        Power-law noise exponent used for the EDF at each tau.
    alpha_source : tuple of str
        How each alpha was chosen: "given", "lag1" (lag-1 autocorrelation), "carried" (from
        the previous tau, too few points to identify) or "default" (white FM).
    dropped_tau : ndarray
        Requested taus that were left out, with the reason in ``dropped_reason``.
    """

    statistic: str
    tau: NDArray[np.float64]
    dev: NDArray[np.float64]
    n: NDArray[np.int64]
    edf: NDArray[np.float64]
    ci_low: NDArray[np.float64]
    ci_high: NDArray[np.float64]
    alpha: NDArray[np.int64]
    alpha_source: tuple[str, ...]
    ci_level: float
    rate_hz: float
    n_samples: int
    data_type: str
    integer_input: bool
    dropped_tau: NDArray[np.float64]
    dropped_reason: str
    stop_ratio: float
    notes: tuple[str, ...] = ()

    @property
    def m(self) -> NDArray[np.int64]:
        """Averaging factors tau * rate_hz."""
        return np.rint(self.tau * self.rate_hz).astype(np.int64)

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict (lists of floats; NaN never occurs)."""
        return {
            "statistic": self.statistic,
            "tau_s": self.tau.tolist(),
            "dev": self.dev.tolist(),
            "n": self.n.tolist(),
            "edf": self.edf.tolist(),
            "ci_low": self.ci_low.tolist(),
            "ci_high": [x if math.isfinite(x) else None for x in self.ci_high.tolist()],
            "ci_level": self.ci_level,
            "alpha": self.alpha.tolist(),
            "dropped_tau_s": self.dropped_tau.tolist(),
            "dropped_reason": self.dropped_reason,
        }


@dataclass(frozen=True)
class AllanResults:
    """Per-column results of a 2-D input: ``results[i]`` is column i's :class:`AllanResult`.

    ``tau`` and ``n`` are shared by the columns; ``dev``, ``edf``, ``ci_low``, ``ci_high`` are
    stacked with shape (columns, taus).
    """

    columns: tuple[AllanResult, ...]

    def __getitem__(self, index: int) -> AllanResult:
        return self.columns[index]

    def __len__(self) -> int:
        return len(self.columns)

    def __iter__(self) -> Iterator[AllanResult]:
        return iter(self.columns)

    @property
    def statistic(self) -> str:
        return self.columns[0].statistic

    @property
    def tau(self) -> NDArray[np.float64]:
        return self.columns[0].tau

    @property
    def n(self) -> NDArray[np.int64]:
        return self.columns[0].n

    @property
    def dev(self) -> NDArray[np.float64]:
        return np.vstack([c.dev for c in self.columns])

    @property
    def edf(self) -> NDArray[np.float64]:
        return np.vstack([c.edf for c in self.columns])

    @property
    def ci_low(self) -> NDArray[np.float64]:
        return np.vstack([c.ci_low for c in self.columns])

    @property
    def ci_high(self) -> NDArray[np.float64]:
        return np.vstack([c.ci_high for c in self.columns])

    @property
    def alpha(self) -> NDArray[np.int64]:
        return np.vstack([c.alpha for c in self.columns])

    @property
    def m(self) -> NDArray[np.int64]:
        return self.columns[0].m

    @property
    def rate_hz(self) -> float:
        return self.columns[0].rate_hz

    @property
    def n_samples(self) -> int:
        return self.columns[0].n_samples

    @property
    def ci_level(self) -> float:
        return self.columns[0].ci_level

    @property
    def dropped_tau(self) -> NDArray[np.float64]:
        return self.columns[0].dropped_tau

    @property
    def dropped_reason(self) -> str:
        return self.columns[0].dropped_reason

    @property
    def stop_ratio(self) -> float:
        return self.columns[0].stop_ratio

    @property
    def data_type(self) -> str:
        return self.columns[0].data_type

    @property
    def integer_input(self) -> bool:
        return self.columns[0].integer_input


# ----------------------------------------------------------------------------------------------
# Input validation and the prefix-sum sources
# ----------------------------------------------------------------------------------------------


@dataclass
class _Source:
    """Validated samples, viewed as (rows, columns), with what the kernels need to know."""

    y: NDArray[Any]  # (n, k), original dtype, possibly memory-mapped
    rate_hz: float
    data_type: str
    is_int: bool
    centre: NDArray[np.float64]  # removed mean per column (float input), zeros for int
    half_range: NDArray[np.float64]  # int input: max |y - integer centre| per column
    int_centre: NDArray[np.int64]  # int input: integer centre (lo + hi) // 2 per column
    int_lo: NDArray[np.int64]  # int input: smallest sample per column
    int_hi: NDArray[np.int64]  # int input: largest sample per column
    pages: PageReleaser | None = None

    @property
    def n(self) -> int:
        return int(self.y.shape[0])

    @property
    def k(self) -> int:
        return int(self.y.shape[1])

    @property
    def n_phase(self) -> int:
        return self.n + 1 if self.data_type == "rate" else self.n

    def rows(self, start: int, stop: int) -> NDArray[Any]:
        """Rows [start, stop) as a (k, L) array in the working dtype (int64 or float64)."""
        block = self.y[start:stop]
        if self.pages is not None:
            self.pages.note(int(block.nbytes))
        # Always a fresh array: the kernels work in place and must never touch the caller's data.
        if self.is_int:
            out = np.array(block.T, dtype=np.int64, order="C", copy=True)
        else:
            out = np.subtract(block.T, self.centre[:, None], dtype=np.float64, order="C")
        return out


def _rows_into(src: _Source, start: int, stop: int, out: NDArray[Any],
               int_offset: NDArray[Any] | None) -> None:
    """Rows [start, stop) of a source, transposed into ``out`` (k, stop - start) in the working
    dtype: float input less its mean, integer input less ``int_offset`` (exact in int64).
    The values are those of ``src.rows`` (and of ``level1`` in the cascade), without the
    intermediate copy."""
    block = src.y[start:stop]
    if src.pages is not None:
        src.pages.note(int(block.nbytes))
    if src.is_int:
        off = np.zeros((src.k, 1), dtype=np.int64) if int_offset is None else int_offset
        np.subtract(block.T, off, out=out, dtype=np.int64, casting="unsafe")
    else:
        np.subtract(block.T, src.centre[:, None], out=out, dtype=np.float64)


def _validate_rate(rate_hz: float) -> float:
    try:
        rate = float(rate_hz)
    except (TypeError, ValueError) as exc:
        raise AnalysisError(
            f"rate_hz={rate_hz!r} is not a number; give the sample rate in Hz"
        ) from exc
    if not math.isfinite(rate) or rate <= 0.0:
        raise AnalysisError(f"rate_hz={rate_hz!r} must be a finite number > 0 (sample rate in Hz)")
    return rate


def prepare_source(samples: ArrayLike, rate_hz: float, *, data_type: str = "rate") -> _Source:
    """Validate samples and scan them once (non-finite values, mean, integer range).

    Raises
    ------
    AnalysisError
        Empty input, more than 2 dimensions, a non-numeric dtype, NaN or inf (with their count
        and the first index), rate <= 0, an integer record too long to be exact in int64.
    """
    rate = _validate_rate(rate_hz)
    if data_type not in ("rate", "phase"):
        raise AnalysisError(f"data_type={data_type!r}: allowed 'rate' or 'phase'")
    arr = samples if isinstance(samples, np.ndarray) else np.asarray(samples)
    if arr.ndim == 1:
        y = arr[:, None]
    elif arr.ndim == 2:
        y = arr
    else:
        raise AnalysisError(f"samples have {arr.ndim} dimensions; give (n,) or (n, channels)")
    kind = y.dtype.kind
    if kind == "b" or kind not in "iuf":
        raise AnalysisError(
            f"samples of dtype {y.dtype} cannot be analysed; give integer counts or floats"
        )
    n, k = int(y.shape[0]), int(y.shape[1])
    if n == 0 or k == 0:
        raise AnalysisError(f"no samples to analyse (shape {arr.shape})")
    is_int = kind in "iu"
    pages = PageReleaser(arr)
    centre = np.zeros(k)
    half_range = np.zeros(k)
    int_centre = np.zeros(k, dtype=np.int64)
    lo = np.zeros(k, dtype=np.int64)
    hi = np.zeros(k, dtype=np.int64)
    if is_int:
        lo = np.full(k, np.iinfo(np.int64).max, dtype=np.int64)
        hi = np.full(k, np.iinfo(np.int64).min, dtype=np.int64)
        for a in range(0, n, _SCAN_ROWS):
            blk = y[a:a + _SCAN_ROWS]
            pages.note(int(blk.nbytes))
            if y.dtype == np.uint64 and int(blk.max()) > np.iinfo(np.int64).max:
                raise AnalysisError(
                    "uint64 samples above 2^63 - 1 cannot be accumulated in int64")
            # Column by column: a reduction over axis 0 of an (n, k) block runs an inner loop k
            # long (measured 15x slower than k strided 1-D reductions, which allocate nothing).
            for c in range(k):
                col = blk[:, c]
                lo[c] = min(int(lo[c]), int(col.min()))
                hi[c] = max(int(hi[c]), int(col.max()))
        for c in range(k):
            span = int(hi[c]) - int(lo[c])
            half_range[c] = (span + 1) // 2
            int_centre[c] = (int(lo[c]) + int(hi[c])) // 2
            check_integer_record(n_samples=n, span_counts=span, column=c)
    else:
        totals = np.zeros(k)
        bad_count = np.zeros(k, dtype=np.int64)
        first_bad = np.full(k, -1, dtype=np.int64)
        scaled = np.zeros(k)  # blocks whose plain sum overflows, summed as mean parts
        ones = np.ones(min(n, _SCAN_ROWS))
        for a in range(0, n, _SCAN_ROWS):
            blk = np.asarray(y[a:a + _SCAN_ROWS], dtype=np.float64)
            pages.note(int(blk.nbytes))
            # Column sums by one matrix-vector product (measured 2.7x faster than einsum on
            # (n, 3) blocks). A finite sum proves every sample finite (a NaN or an infinity
            # makes the sum NaN or infinite), so the element-wise check runs only when it
            # is not: then it counts the non-finite samples, or finds none (an overflowing
            # sum of huge but finite values) and the block's mean is summed scaled instead.
            with np.errstate(over="ignore", invalid="ignore"):
                sums = ones[:blk.shape[0]] @ blk
            if np.isfinite(sums).all():
                totals += sums
                continue
            finite = np.isfinite(blk)
            if not finite.all():
                for c in range(k):
                    bad = np.flatnonzero(~finite[:, c])
                    if bad.size:
                        bad_count[c] += bad.size
                        if first_bad[c] < 0:
                            first_bad[c] = a + int(bad[0])
            else:
                scaled += (blk / n).sum(axis=0)
        if bad_count.any():
            parts = [
                f"column {c}: {int(bad_count[c])} NaN/inf, first at index {int(first_bad[c])}"
                for c in range(k) if bad_count[c]
            ]
            raise AnalysisError(
                "samples contain non-finite values (" + "; ".join(parts) + "); the Allan "
                "statistics need a gap-free record: cut the record at the gap or fill it "
                "explicitly before analysis"
            )
        centre = totals / n + scaled
    return _Source(y=y, rate_hz=rate, data_type=data_type, is_int=is_int, centre=centre,
                   half_range=half_range, int_centre=int_centre, int_lo=lo, int_hi=hi,
                   pages=pages)


class _Prefix:
    """Windows of the prefix sums X (shape (k, M)), in int64 or float64."""

    k: int
    M: int
    dtype: np.dtype[Any]

    def window(self, start: int, length: int) -> NDArray[Any]:
        raise NotImplementedError

    def strided(self, m: int, limit: int | None = None) -> NDArray[Any]:
        """X[:, ::m] as an array (k, ceil(M / m)), or its first ``limit`` columns."""
        raise NotImplementedError


class _MemoryPrefix(_Prefix):
    def __init__(self, src: _Source) -> None:
        self.k = src.k
        self.dtype = np.dtype(np.int64 if src.is_int else np.float64)
        if src.data_type == "rate":
            self.M = src.n + 1
            X = np.empty((src.k, self.M), dtype=self.dtype)
            X[:, 0] = 0
            carry = np.zeros(src.k, dtype=self.dtype)
            for a in range(0, src.n, _SCAN_ROWS):
                b = min(a + _SCAN_ROWS, src.n)
                blk = src.rows(a, b)
                np.cumsum(blk, axis=1, out=X[:, a + 1:b + 1])
                X[:, a + 1:b + 1] += carry[:, None]
                carry = X[:, b].copy()
        else:
            self.M = src.n
            X = np.empty((src.k, self.M), dtype=self.dtype)
            for a in range(0, src.n, _SCAN_ROWS):
                b = min(a + _SCAN_ROWS, src.n)
                X[:, a:b] = src.rows(a, b)
        self.X = X

    def window(self, start: int, length: int) -> NDArray[Any]:
        return self.X[:, start:start + length]

    def strided(self, m: int, limit: int | None = None) -> NDArray[Any]:
        return self.X[:, ::m][:, :limit]


class _StreamPrefix(_Prefix):
    """Prefix sums computed on demand from the samples, with a carry every _STRIDE samples."""

    def __init__(self, src: _Source) -> None:
        self.src = src
        self.k = src.k
        self.dtype = np.dtype(np.int64 if src.is_int else np.float64)
        self.rate = src.data_type == "rate"
        self.M = src.n + 1 if self.rate else src.n
        if self.rate:
            nb = (src.n + _STRIDE - 1) // _STRIDE
            carries = np.zeros((src.k, nb + 1), dtype=self.dtype)
            for b in range(nb):
                a = b * _STRIDE
                carries[:, b + 1] = carries[:, b] + src.rows(a, min(a + _STRIDE, src.n)).sum(axis=1)
            self.carries = carries

    def _value(self, pos: int) -> NDArray[Any]:
        """X at ``pos`` (rate data), shape (k,)."""
        b, r = divmod(pos, _STRIDE)
        base = self.carries[:, b].copy()
        if r:
            base += self.src.rows(b * _STRIDE, b * _STRIDE + r).sum(axis=1)
        return base

    def window(self, start: int, length: int) -> NDArray[Any]:
        if not self.rate:
            return self.src.rows(start, start + length)
        out = np.empty((self.k, length), dtype=self.dtype)
        out[:, 0] = self._value(start)
        if length > 1:
            np.cumsum(self.src.rows(start, start + length - 1), axis=1, out=out[:, 1:])
            out[:, 1:] += out[:, :1]
        return out

    def strided(self, m: int, limit: int | None = None) -> NDArray[Any]:
        count = (self.M + m - 1) // m
        if limit is not None:
            count = min(count, limit)
        out = np.empty((self.k, count), dtype=self.dtype)
        idx = 0
        step = max(_BLOCK // m, 1) * m
        span = min(self.M, (count - 1) * m + 1)
        for a in range(0, span, step):
            w = self.window(a, min(step, span - a))
            sel = w[:, ::m]
            out[:, idx:idx + sel.shape[1]] = sel
            idx += sel.shape[1]
        return out


class _ArrayPrefix(_MemoryPrefix):
    """Prefix sums of a source written into a given (k, >= M) buffer, or a new one."""

    def __init__(self, src: _Source, buffer: NDArray[Any] | None = None) -> None:
        self.k = src.k
        self.dtype = np.dtype(np.int64 if src.is_int else np.float64)
        self.M = src.n + 1 if src.data_type == "rate" else src.n
        if buffer is None or buffer.shape[1] < self.M or buffer.dtype != self.dtype:
            buffer = np.empty((src.k, self.M), dtype=self.dtype)
        X = buffer[:, :self.M]
        if src.data_type == "rate" and _use_compiled():
            assert _compiled is not None
            X[:, 0] = 0
            carries: list[Any] = [0.0 if self.dtype == np.float64 else 0] * src.k
            for a in range(0, src.n, _SCAN_ROWS):
                b = min(a + _SCAN_ROWS, src.n)
                blk = src.rows(a, b)
                for c in range(src.k):  # one pass per row: the running sum, carried on
                    carries[c] = _compiled.prefix(X[c, a + 1:b + 1], blk[c], carries[c])
        elif src.data_type == "rate":
            X[:, 0] = 0
            carry = np.zeros(src.k, dtype=self.dtype)
            for a in range(0, src.n, _SCAN_ROWS):
                b = min(a + _SCAN_ROWS, src.n)
                np.cumsum(src.rows(a, b), axis=1, out=X[:, a + 1:b + 1])
                X[:, a + 1:b + 1] += carry[:, None]
                carry = X[:, b].copy()
        else:
            for a in range(0, src.n, _SCAN_ROWS):
                b = min(a + _SCAN_ROWS, src.n)
                X[:, a:b] = src.rows(a, b)
        self.X = X


def _make_prefix(src: _Source, max_memory_bytes: int) -> _Prefix:
    need = src.k * (src.n + 1) * 8
    if need <= max_memory_bytes:
        return _MemoryPrefix(src)
    return _StreamPrefix(src)


# ----------------------------------------------------------------------------------------------
# Kernels: sums of squares of differences, block by block
# ----------------------------------------------------------------------------------------------

_COEFFS: dict[int, tuple[int, ...]] = {2: (1, -2, 1), 3: (-1, 3, -3, 1)}


def _difference(P: _Prefix, start: int, length: int, m: int, order: int) -> NDArray[Any]:
    """d_i = sum_c coef_c X_{i + c m} for i in [start, start + length), shape (k, length)."""
    span = order * m
    if span <= _BLOCK:
        w = P.window(start, length + span)
        parts = [w[:, c * m:c * m + length] for c in range(order + 1)]
    else:
        parts = [P.window(start + c * m, length) for c in range(order + 1)]
    if order == 2:
        out = np.subtract(parts[2], parts[1])
        out -= parts[1]
        out += parts[0]
        return out
    out = np.subtract(parts[3], parts[0])
    tmp = np.subtract(parts[1], parts[2])
    tmp *= 3
    out += tmp
    return out


def _sumsq(d: NDArray[Any]) -> NDArray[np.float64]:
    """Per-row sum of squares in float64 (exact ints converted first).

    BLAS ``dot`` on each contiguous row: measured 2-4x faster than ``einsum`` on the
    cache-sized blocks used here (it is the inner loop of every kernel).
    """
    f = d if d.dtype == np.float64 else d.astype(np.float64)
    if f.ndim == 1:
        return np.array([_dot(f, f)])
    out = np.empty(f.shape[0])
    for i in range(f.shape[0]):
        row = f[i]
        out[i] = _dot(row, row)
    return out


# OpenBLAS runs ``dot`` on one thread up to 10000 elements and wakes its worker threads above;
# on a loaded machine those wake-ups cost 10x the sum itself (measured), so the sums are taken
# in pieces that stay single-threaded.
_DOT_PIECE = 8192


def _dot(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """Sum of a * b for 1-D float64 arrays (BLAS, in single-threaded pieces).

    The pieces go as rows of one ``np.vecdot`` call (one Python call, not one per piece).
    """
    n = a.shape[0]
    if n <= _DOT_PIECE:
        return float(np.dot(a, b))
    q = n // _DOT_PIECE
    cut = q * _DOT_PIECE
    total = float(np.vecdot(a[:cut].reshape(q, _DOT_PIECE), b[:cut].reshape(q, _DOT_PIECE)).sum())
    if cut < n:
        total += float(np.dot(a[cut:], b[cut:]))
    return total


def _dot_any(a: NDArray[Any]) -> float:
    """Sum of squares of a 1-D array in float64 (integers converted first)."""
    f = a if a.dtype == np.float64 else a.astype(np.float64)
    return _dot(f, f)


#: The OADEV sum by sums of squares (:func:`_oadev_by_sums`) is kept when it is at least
#: 1/_CANCEL_RATIO of the magnitudes it is formed from: its rounding error is then below
#: _CANCEL_RATIO times that of the sums themselves (~1e-14 relative), far below the 1e-10 the
#: results are checked to. White noise gives a ratio of 3; strongly correlated D (random walk
#: at small m) falls back to the explicit differences.
_CANCEL_RATIO = 16.0


def _oadev_by_sums(D: NDArray[Any], nxt: NDArray[Any], m: int, cnt: int,
                   known: tuple[float, int] | None) -> tuple[float | None, tuple[float, int]]:
    """sum_{j<cnt} (D[j+m] - D[j])^2 without forming the differences.

    With a = D[j], b = D[j+m] and a + b = nxt[j] (the next level of the cascade, computed
    anyway): sum (b - a)^2 = 2 sum a^2 + 2 sum b^2 - sum (a + b)^2. The first two are one sum
    of squares over [0, cnt + m) less its m-point ends; ``known`` = (sum of squares of D over
    [0, k), k) from the previous level's ``nxt`` saves most of it. Returns (value or None when
    it cancels, the sum of squares of ``nxt`` over [0, cnt)) for the next level.
    """
    c_sum = _dot_any(nxt[:cnt])
    if known is not None and known[1] <= cnt + m:
        q = known[0] + _dot_any(D[known[1]:cnt + m])
    else:
        q = _dot_any(D[:cnt + m])
    head = _dot_any(D[:m])
    tail = _dot_any(D[cnt:cnt + m])
    value = 2.0 * (q - tail) + 2.0 * (q - head) - c_sum
    if value * _CANCEL_RATIO < 4.0 * q + c_sum:
        return None, (c_sum, cnt)
    return value, (c_sum, cnt)


def _sum_sq_overlapping(P: _Prefix, m: int, order: int, n_terms: int) -> NDArray[np.float64]:
    acc = np.zeros(P.k)
    for a in range(0, n_terms, _BLOCK):
        acc += _sumsq(_difference(P, a, min(_BLOCK, n_terms - a), m, order))
    return acc


def _sum_sq_strided(P: _Prefix, m: int, order: int) -> tuple[NDArray[np.float64], int]:
    Xs = P.strided(m)
    if order == 2:
        d = Xs[:, 2:] - 2 * Xs[:, 1:-1] + Xs[:, :-2]
    else:
        d = Xs[:, 3:] - 3 * Xs[:, 2:-1] + 3 * Xs[:, 1:-2] - Xs[:, :-3]
    return _sumsq(d), int(d.shape[1])


def _sum_sq_modified(P: _Prefix, m: int, n_terms: int, exact_int: bool) -> NDArray[np.float64]:
    """sum_j (sum_{i=j}^{j+m-1} d_i)^2 for j in [0, n_terms), d the lag-m second difference.

    The inner sum slides by one: inner_{j+1} = inner_j + d_{j+m} - d_j, evaluated per block as
    a cumulative sum with a carry. In int64 it is exact while |inner| < 2^63 (``exact_int``);
    otherwise the exact int64 differences are summed in float64.
    """
    wdtype: np.dtype[Any] = P.dtype if exact_int else np.dtype(np.float64)
    # inner_0 = d_0 + ... + d_{m-1}
    carry = np.zeros(P.k, dtype=wdtype)
    for a in range(0, m, _BLOCK):
        carry += _difference(P, a, min(_BLOCK, m - a), m, 2).astype(wdtype).sum(axis=1)
    acc = _sumsq(carry[:, None])
    for a in range(0, n_terms - 1, _BLOCK):
        L = min(_BLOCK, n_terms - 1 - a)
        lead = _difference(P, a + m, L, m, 2).astype(wdtype, copy=False)
        lag = _difference(P, a, L, m, 2).astype(wdtype, copy=False)
        lead -= lag
        inner = np.cumsum(lead, axis=1)
        inner += carry[:, None]
        acc += _sumsq(inner)
        carry = inner[:, -1].copy()
    return acc


class _Walker:
    """Consecutive windows of the prefix sums X of a streamed rate source, forwards or
    backwards, each block extending the previous one by a cumulative sum (no re-summing)."""

    def __init__(self, P: _StreamPrefix, start: int, step: int) -> None:
        self.P = P
        self.pos = start
        self.step = step  # +1 forwards, -1 backwards
        self.x = P._value(start)

    def take(self, L: int) -> NDArray[Any]:
        """X at pos, pos+step, ..., L values; advances pos by L steps."""
        src = self.P.src
        out = np.empty((self.P.k, L), dtype=self.P.dtype)
        out[:, 0] = self.x
        if self.step > 0:
            c = np.cumsum(src.rows(self.pos, self.pos + L), axis=1)
            out[:, 1:] = self.x[:, None] + c[:, :-1]
            self.x = self.x + c[:, -1]
        else:
            lo = self.pos - L
            if lo >= 0:
                r = np.cumsum(src.rows(lo, self.pos)[:, ::-1], axis=1)
                out[:, 1:] = self.x[:, None] - r[:, :-1]
                self.x = self.x - r[:, -1]
            else:  # the last block reaches X_0: only L values exist from pos down to 0
                r = np.cumsum(src.rows(0, self.pos)[:, ::-1], axis=1)
                out[:, 1:] = self.x[:, None] - r
        self.pos += self.step * L
        return out


def _edge_sums_stream(P: _StreamPrefix, m: int) -> NDArray[np.float64]:
    """TOTDEV's reflected end terms (see :func:`_sum_sq_total`) walking the streamed record."""
    acc = np.zeros(P.k)
    if m < 2:
        return acc
    M = P.M
    x_first = P._value(0)
    x_last = P._value(M - 1)
    # left end: centres i = 1..m-1 use X_{m-i} (downwards from m-1), X_i, X_{i+m}
    refl, mid, right = _Walker(P, m - 1, -1), _Walker(P, 1, 1), _Walker(P, m + 1, 1)
    for a in range(1, m, _BLOCK):
        L = min(_BLOCK, m - a)
        d = 2 * x_first[:, None] - refl.take(L) - 2 * mid.take(L) + right.take(L)
        acc += _sumsq(d)
    # right end: centres i = M-m..M-2 use X_{i-m}, X_i and X_{2(M-1)-i-m} (downwards from M-2)
    left, mid, refl = _Walker(P, M - 2 * m, 1), _Walker(P, M - m, 1), _Walker(P, M - 2, -1)
    for a in range(M - m, M - 1, _BLOCK):
        L = min(_BLOCK, M - 1 - a)
        d = left.take(L) - 2 * mid.take(L) + 2 * x_last[:, None] - refl.take(L)
        acc += _sumsq(d)
    return acc


def _sum_sq_total(P: _Prefix, m: int, interior: NDArray[np.float64]) -> NDArray[np.float64]:
    """TOTDEV sum: the OADEV sum (``interior``) plus the reflected end terms, no 3N copy.

    Left end, centres i = 1..m-1: X*_{i-m} = 2 X_0 - X_{m-i}. Right end, centres
    i = M-m..M-2: X*_{i+m} = 2 X_{M-1} - X_{2(M-1)-i-m}. Both are read as reversed windows.
    """
    acc = interior.copy()
    if m < 2:
        return acc
    if isinstance(P, _StreamPrefix) and P.rate:
        return acc + _edge_sums_stream(P, m)
    M = P.M
    if isinstance(P, _MemoryPrefix) and _use_compiled():
        assert _compiled is not None
        for c in range(P.k):
            acc[c] += _compiled.total_edges(P.X[c], M, m)
        return acc
    x_first = P.window(0, 1)[:, 0]
    x_last = P.window(M - 1, 1)[:, 0]
    # In-place ops on one block buffer (the ends of the top levels are millions of points).
    t = np.empty((P.k, min(_BLOCK, m)), dtype=P.dtype)
    for a in range(1, m, _BLOCK):
        L = min(_BLOCK, m - a)
        # centres i = a .. a+L-1: d = X_{i+m} - X_{m-i} - 2 X_i + 2 X_0
        d = t[:, :L]
        np.subtract(P.window(a + m, L), P.window(m - a - L + 1, L)[:, ::-1], out=d)
        mid = P.window(a, L)
        d -= mid
        d -= mid
        if x_first.any():
            d += 2 * x_first[:, None]
        acc += _sumsq(d)
    for a in range(M - m, M - 1, _BLOCK):
        L = min(_BLOCK, M - 1 - a)
        # centres i = a .. a+L-1; reflected index 2(M-1) - i - m runs downwards:
        # d = X_{i-m} - X_{2(M-1)-i-m} - 2 X_i + 2 X_{M-1}
        hi_idx = 2 * (M - 1) - a - m
        d = t[:, :L]
        np.subtract(P.window(a - m, L), P.window(hi_idx - L + 1, L)[:, ::-1], out=d)
        mid = P.window(a, L)
        d -= mid
        d -= mid
        d += 2 * x_last[:, None]
        acc += _sumsq(d)
    return acc


# ----------------------------------------------------------------------------------------------
# Tau grids
# ----------------------------------------------------------------------------------------------


def _min_phase_points(stat: str, m: int) -> int:
    """Fewest phase points M for one term at averaging factor m."""
    if stat in ("adev", "oadev"):
        return 2 * m + 1
    if stat in ("mdev", "tdev"):
        return 3 * m
    if stat in ("hdev", "ohdev"):
        return 3 * m + 1
    return 3  # totdev: M - 2 >= 1 with m <= (M - 1) / 2, see _max_m


def _max_m(stat: str, n_points: int, n_phase: int, stop_ratio: float) -> int:
    by_ratio = math.floor(n_points / stop_ratio) if stop_ratio > 0 else n_points
    if stat in ("adev", "oadev", "totdev"):
        by_def = (n_phase - 1) // 2
    elif stat in ("mdev", "tdev"):
        by_def = n_phase // 3
    else:
        by_def = (n_phase - 1) // 3
    return max(0, min(by_ratio, by_def))


def _tau_grid_m(taus: str | Sequence[float] | NDArray[np.float64], *, rate_hz: float,
               m_max: int, per_decade: int | None = None) -> tuple[NDArray[np.int64],
                                                                  NDArray[np.float64], str]:
    """Averaging factors for a tau specification, and the requested taus left out.

    Returns (m, dropped_tau_s, note).
    """
    note = ""
    if per_decade is not None:
        if isinstance(taus, str) and taus not in TAU_KEYWORDS:
            raise AnalysisError(
                f"unknown tau keyword {taus!r}; valid: {', '.join(TAU_KEYWORDS)}, a sequence "
                "of taus in seconds, or per_decade=K"
            )
        if not isinstance(taus, str):
            raise AnalysisError("give either explicit taus or per_decade=K, not both")
        k = int(per_decade)
        if k < 1:
            raise AnalysisError(f"per_decade={per_decade} must be an integer >= 1")
        top = max(m_max, 1)
        exps = np.arange(0, math.floor(math.log10(top) * k + 1e-9) + 1) / k
        m = np.unique(np.rint(10.0**exps).astype(np.int64))
        return m[m <= m_max], np.zeros(0), note
    if isinstance(taus, str):
        if taus == "octave":
            m = 2 ** np.arange(0, max(m_max, 1).bit_length(), dtype=np.int64)
        elif taus == "decade":
            vals = []
            dec = 1
            while dec <= max(m_max, 1):
                vals.extend([dec, 2 * dec, 4 * dec])
                dec *= 10
            m = np.array(vals, dtype=np.int64)
        elif taus == "all":
            m = np.arange(1, max(m_max, 0) + 1, dtype=np.int64)
        else:
            raise AnalysisError(
                f"unknown tau keyword {taus!r}; valid: {', '.join(TAU_KEYWORDS)}, a sequence "
                "of taus in seconds, or per_decade=K"
            )
        return m[m <= m_max], np.zeros(0), note
    req = np.atleast_1d(np.asarray(taus, dtype=np.float64))
    if req.size == 0:
        raise AnalysisError("the explicit tau list is empty")
    if not np.all(np.isfinite(req)) or np.any(req <= 0):
        raise AnalysisError(f"explicit taus must be finite and > 0 s, got {req.tolist()}")
    m_float = req * rate_hz
    m = np.maximum(np.rint(m_float).astype(np.int64), 1)
    off = np.abs(m - m_float) > 1e-9 * np.maximum(m_float, 1.0)
    if off.any():
        note = (f"{int(off.sum())} requested taus are not multiples of 1/rate and were rounded "
                "to the nearest multiple")
    keep = m <= m_max
    dropped = req[~keep]
    return np.unique(m[keep]), dropped, note


# ----------------------------------------------------------------------------------------------
# The driver
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Options:
    taus: Any
    per_decade: int | None
    stop_ratio: float | None
    alpha: int | None
    ci_level: float
    max_memory_bytes: int


#: Most averaged values the lag-1 noise identification looks at per tau: r1 is then good to
#: ~0.01 (1/sqrt(n)), far finer than the rounding of alpha to an integer needs, and the
#: identification costs no memory worth mentioning.
NOISE_ID_MAX_POINTS = 1 << 14


def _alpha_of(z: NDArray[np.float64]) -> int | None:
    return _edf.lag1_noise_alpha(z)


def _assign_alpha(zs: dict[int, NDArray[np.float64] | None], k: int,
                  given: int | None) -> dict[int, list[tuple[int, str]]]:
    """Noise exponent per m and column: given, lag-1 ACF, carried from the previous tau, or
    the default white FM (see :data:`bench.analysis.edf.DEFAULT_ALPHA`)."""
    out: dict[int, list[tuple[int, str]]] = {}
    last: list[tuple[int, str] | None] = [None] * k
    for m in sorted(zs):
        if given is not None:
            out[m] = [(int(given), "given")] * k
            continue
        z = zs[m]  # rows (one per column) of averaged rates, or None
        row: list[tuple[int, str]] = []
        for c in range(k):
            a = _alpha_of(z[c]) if z is not None and z[c] is not None else None
            prev = last[c]
            if a is not None:
                item = (a, "lag1")
            elif prev is not None:
                item = (prev[0], "carried")
            else:
                item = (_edf.DEFAULT_ALPHA, "default")
            last[c] = item
            row.append(item)
        out[m] = row
    return out


@functools.lru_cache(maxsize=4096)
def _edf_for(stat: str, alpha: int, m: int, n_phase: int, n_samples: int) -> float:
    if stat == "totdev":
        return _edf.edf_totvar(alpha=alpha, m=m, n_samples=n_samples, n_phase=n_phase)
    d = 3 if stat in ("hdev", "ohdev") else 2
    a = max(alpha, 2 - 2 * d)  # Greenhall needs alpha + 2d > 1
    return _edf.edf_greenhall(
        alpha=a, d=d, m=m, n_phase=n_phase,
        overlapping=stat not in ("adev", "hdev"),
        modified=stat in ("mdev", "tdev"),
    )


@dataclass
class _Sums:
    """Sums of squared differences per (statistic, m), with their number of terms."""

    values: dict[tuple[str, int], NDArray[np.float64]]
    counts: dict[tuple[str, int], int]
    z: dict[int, Any]  # m -> (k, count) array or list of per-column rows, or None


def _is_pow2(m: int) -> bool:
    return m >= 1 and (m & (m - 1)) == 0


def _blocked_sumsq_lag(A: NDArray[Any], m: int, length: int, order: int) -> NDArray[np.float64]:
    """sum_j (Delta_m^order A)_j^2 over j in [0, length) for order 1 or 2, in cache blocks."""
    k = A.shape[0]
    acc = np.zeros(k)
    buf = np.empty((k, min(_BLOCK, max(length, 1))), dtype=A.dtype)
    for a in range(0, length, _BLOCK):
        L = min(_BLOCK, length - a)
        b = buf[:, :L]
        if order == 1:
            np.subtract(A[:, a + m:a + m + L], A[:, a:a + L], out=b)
        else:
            np.subtract(A[:, a + 2 * m:a + 2 * m + L], A[:, a + m:a + m + L], out=b)
            b -= A[:, a + m:a + m + L]
            b += A[:, a:a + L]
        acc += _sumsq(b)
    return acc


class _Decimator:
    """Non-overlapping m-sample sums S_m[i] = y_{im} + ... + y_{im+m-1}, m = 1, 2, 4, ...

    Built by pair sums, S_2m[i] = S_m[2i] + S_m[2i+1], chunk by chunk (chunks are aligned to
    every m up to the chunk length), then on the per-chunk totals. ``full`` levels are kept
    whole (ADEV, HDEV); ``ident`` levels keep their first :data:`NOISE_ID_MAX_POINTS` values
    for the noise identification.
    """

    def __init__(self, k: int, full: set[int], ident: set[int], top: int, chunk: int) -> None:
        self.k = k
        self.full = full
        self.ident = ident
        self.top = top
        self.chunk = chunk
        self.parts: dict[int, list[NDArray[Any]]] = {m: [] for m in full | ident}
        self.count: dict[int, int] = dict.fromkeys(self.parts, 0)
        self.tops: list[NDArray[Any]] = []

    def _take(self, m: int, S: NDArray[Any]) -> None:
        # Copies, not views: a view would keep the whole chunk array alive.
        if m in self.full:
            self.parts[m].append(S.copy())
            self.count[m] += S.shape[1]
        elif m in self.ident and self.count[m] < NOISE_ID_MAX_POINTS:
            part = S[:, :NOISE_ID_MAX_POINTS - self.count[m]].copy()
            self.parts[m].append(part)
            self.count[m] += part.shape[1]

    def _wanted(self, m: int) -> bool:
        return m in self.full or (m in self.ident and self.count[m] < NOISE_ID_MAX_POINTS)

    def feed(self, block: NDArray[Any]) -> None:
        # Start at the lowest level this block still contributes to (the identification levels
        # fill up after their first NOISE_ID_MAX_POINTS values): S_m0 by one reshaped sum,
        # then pair sums upwards. Levels below m0 are skipped, which is most of the work.
        m0 = 1
        while m0 < min(self.top, self.chunk) and not self._wanted(m0):
            m0 *= 2
        if not self._wanted(m0) and not (self.top > self.chunk and m0 == self.chunk):
            return
        if m0 == 1:
            S = block
        else:
            q = block.shape[1] // m0
            if q == 0:
                return
            S = block[:, :q * m0].reshape(block.shape[0], q, m0).sum(axis=2)
        m = m0
        while True:
            self._take(m, S)
            if m >= self.top or m >= self.chunk:
                break
            L = (S.shape[1] // 2) * 2
            if L == 0:
                return
            S = S[:, 0:L:2] + S[:, 1:L:2]
            m *= 2
        if m == self.chunk and S.shape[1] == 1:
            self.tops.append(S)

    def finish(self) -> dict[int, NDArray[Any]]:
        m = self.chunk
        if m < self.top and self.tops:
            S = np.concatenate(self.tops, axis=1)
            while m < self.top:
                L = (S.shape[1] // 2) * 2
                if L == 0:
                    break
                S = S[:, 0:L:2] + S[:, 1:L:2]
                m *= 2
                self._take(m, S)
        return {m: np.concatenate(p, axis=1) if p else np.zeros((self.k, 0))
                for m, p in self.parts.items()}


def _cascade(src: _Source, wanted: dict[str, set[int]], noise_ms: set[int], *,
             stream: bool = False) -> _Sums:
    """All statistics at power-of-two m from overlapping window sums D_m and G_m.

    D_m[j] = y_j + ... + y_{j+m-1} (m-sample sums of the rate) and G_m = the m-sample sums of
    D_m. Then the OADEV difference is D_m[j+m] - D_m[j], the OHDEV one
    D_m[j+2m] - 2 D_m[j+m] + D_m[j], and the MDEV inner sum G_m[j+m] - G_m[j]; the
    non-overlapping ones use D_m[im] (:class:`_Decimator`). Going from m to 2m costs one add
    per element, D_2m[j] = D_m[j] + D_m[j+m] and G_2m[j] = G_m[j] + 2 G_m[j+m] + G_m[j+2m].
    The window sums are as small as the noise they carry, so float64 keeps ~1e-16 relative
    precision at every tau, with no cumulative sum over the record.

    Cache blocking: every level m <= _SMALL_TOP is computed inside chunks of _CHUNK samples
    (plus a halo of 4 m_max) that stay in the CPU cache through all those levels; the levels
    above continue on whole-record arrays, doubled in place block by block (each block reads
    only indices at or after its own start, which later blocks have not changed yet).
    """
    k = src.k
    rate = src.data_type == "rate"
    n_rate = src.n if rate else src.n - 1
    work = np.int64 if src.is_int else np.float64
    centre = np.zeros((k, 1), dtype=work)
    R = 0.0
    if src.is_int:
        # Offset-free increments: centre them, then |D_m| <= m R exactly in int64.
        if rate:
            lo, hi = src.int_lo, src.int_hi
        else:
            lo = np.full(k, np.iinfo(np.int64).max, dtype=np.int64)
            hi = np.full(k, np.iinfo(np.int64).min, dtype=np.int64)
            for a in range(0, n_rate, _SCAN_ROWS):
                d1 = np.diff(src.rows(a, min(a + _SCAN_ROWS, n_rate) + 1), axis=1)
                lo = np.minimum(lo, d1.min(axis=1))
                hi = np.maximum(hi, d1.max(axis=1))
        centre = ((lo + hi) // 2).astype(np.int64)[:, None]
        R = float(max(int(((hi - lo + 1) // 2).max()), 1))

    def level1(a: int, b: int) -> NDArray[Any]:
        out = src.rows(a, b) if rate else np.diff(src.rows(a, b + 1), axis=1)
        if src.is_int:
            out -= centre
        return out

    def g_stays_int(m: int) -> bool:
        # Inner sums at level m are at most 2 m^2 R; keep a factor 2 of margin below 2^63.
        return src.is_int and _g_fits_int64(m, R)

    mdev_ms = wanted.get("mdev", set()) | wanted.get("tdev", set())
    d_ms = wanted.get("oadev", set()) | wanted.get("totdev", set()) | wanted.get("ohdev", set())
    strided_ms = wanted.get("adev", set()) | wanted.get("hdev", set())
    top_d = max(d_ms) if d_ms else 0
    top_g = max(mdev_ms) if mdev_ms else 0
    top_s = max(strided_ms | noise_ms) if (strided_ms | noise_ms) else 0
    top = max(top_d, top_g)
    values: dict[tuple[str, int], NDArray[np.float64]] = {}
    counts: dict[tuple[str, int], int] = {}

    # The compiled kernel does every level as one fused pass over the whole record, so there
    # are no chunked levels (m_s = 0) and the whole-record arrays start at level 1.
    compiled = _use_compiled() and not stream
    if compiled:
        m_s, halo, chunk, m_g = 0, 0, _SCAN_ROWS, 1
    else:
        m_s = min(max(top, 1), _SMALL_TOP)
        # Samples needed after a chunk: G_2m_s is built from 4 m_s - 2 of them, OHDEV at m_s
        # reads D_m_s up to 3 m_s - 1 ahead, D_2m_s (OADEV, TOTDEV) 2 m_s - 1.
        halo = (4 if top_g else 3 if wanted.get("ohdev") else 2) * m_s
        chunk = max(_CHUNK, halo)
        m_g = 2 * m_s  # first whole-record level
    # Streamed (record larger than the memory budget): only the chunked levels run here; the
    # levels above m_s read windows of prefix sums computed on the fly.
    glob_d = top_d > m_s and not stream
    glob_g = top_g > m_s and not stream
    # D_glob gets one spare column per m_g so that TOTDEV's prefix sums can reuse it later.
    D_store = np.empty((k, n_rate + 1), dtype=work) if glob_d else None
    D_glob = D_store[:, :max(n_rate - m_g + 1, 0)] if D_store is not None else None
    G_glob = (np.empty((k, max(n_rate - 2 * m_g + 2, 0)),
                       dtype=np.int64 if g_stays_int(m_g) else np.float64)
              if glob_g else None)
    dec = _Decimator(k, strided_ms, noise_ms, max(top_s, 1), chunk)
    cap = chunk + halo
    store: dict[Any, list[Any]] = {}

    def buf(dtype: Any, i: int) -> NDArray[Any]:
        # Buffers allocated on first use: OADEV needs three, MDEV three more.
        key = np.dtype(dtype)
        slots = store.setdefault(key, [None] * 6)
        if slots[i] is None:
            slots[i] = np.empty((1, cap), dtype=key)  # one column at a time
        return slots[i]  # type: ignore[no-any-return]

    acc: dict[tuple[str, int], NDArray[np.float64]] = {}
    oad_ms = wanted.get("oadev", set()) | wanted.get("totdev", set())
    oh_ms = wanted.get("ohdev", set())

    def add_to(local: dict[tuple[str, int], NDArray[np.float64]], key: tuple[str, int],
               v: NDArray[np.float64] | float) -> None:
        if key in local:
            local[key] += v
        else:
            local[key] = np.array(v, dtype=np.float64).reshape(1)

    def do_chunk(a: int, c: int, base_all: NDArray[Any]) -> dict[tuple[str, int],
                                                                   NDArray[np.float64]]:
        """All chunked levels of column ``c`` of the chunk starting at ``a``."""
        local: dict[tuple[str, int], NDArray[np.float64]] = {}
        own = min(chunk, n_rate - a)
        base = base_all[c:c + 1]
        # ---- D: OADEV, TOTDEV interior, OHDEV (buffers 0, 1, 2) ----
        if top_d:
            D = base
            di = 0
            m = 1
            # Sum of squares of the current D over [0, known[1]) when known (from the previous
            # level's doubling), so that the next one needs only the extension.
            known: tuple[float, int] | None = None
            while True:
                advance = not (m >= min(top_d, m_g) or (m == m_s and not glob_d))
                L = D.shape[1] - m
                nxt = None
                if advance and L > 0:
                    nxt = buf(work, di)[:, :L]
                    np.add(D[:, :L], D[:, m:m + L], out=nxt)
                next_known: tuple[float, int] | None = None
                if m in d_ms and m <= m_s:
                    if m in oad_ms:
                        cnt = min(own, n_rate - 2 * m + 1 - a)
                        if cnt > 0:
                            v = None
                            if nxt is not None and cnt >= 8 * m:
                                v, next_known = _oadev_by_sums(D[0], nxt[0], m, cnt, known)
                            if v is None:
                                sc = buf(work, 2)[:, :cnt]
                                np.subtract(D[:, m:m + cnt], D[:, :cnt], out=sc)
                                v = _dot_any(sc[0])
                            add_to(local, ("oadev", m), v)
                    if m in oh_ms:
                        cnt = min(own, n_rate - 3 * m + 1 - a)
                        if cnt > 0:
                            d3 = buf(work, 2)[:, :cnt]
                            np.subtract(D[:, 2 * m:2 * m + cnt], D[:, m:m + cnt], out=d3)
                            d3 -= D[:, m:m + cnt]
                            d3 += D[:, :cnt]
                            add_to(local, ("ohdev", m), _dot_any(d3[0]))
                if nxt is None:
                    break
                D = nxt
                known = next_known
                di ^= 1
                m *= 2
            if glob_d and D_glob is not None and m == m_g:
                cnt = min(own, D_glob.shape[1] - a, D.shape[1])
                if cnt > 0:
                    D_glob[c:c + 1, a:a + cnt] = D[:, :cnt]
        # ---- G: MDEV, TDEV (buffers 3, 4, 5) ----
        if top_g:
            G = buf(work, 3)[:, :base.shape[1]]
            G[...] = base
            g_int = src.is_int
            m = 1
            while True:
                L1 = G.shape[1] - m
                L2 = L1 - m
                advance = not (m >= min(top_g, m_g) or (m == m_s and not glob_g)) and L2 > 0
                # Integer inner sums about to leave the int64 range continue in float64 from
                # the exact integers (converted before the doubling, after this level's sums).
                convert = g_int and not g_stays_int(2 * m)
                h = None
                if advance and not convert:
                    h = buf(G.dtype, 4)[:, :L1]
                    np.add(G[:, :L1], G[:, m:m + L1], out=h)
                if m in mdev_ms and m <= m_s:
                    cnt = min(own, n_rate - 3 * m + 2 - a)
                    if cnt > 0:
                        v = None
                        if h is not None and cnt >= 8 * m:
                            # The inner sums G[j+m] - G[j] from sums of squares of G and of
                            # h = G[j] + G[j+m], as for OADEV (see _oadev_by_sums).
                            v, _known = _oadev_by_sums(G[0], h[0], m, cnt, None)
                        if v is None:
                            sg = buf(G.dtype, 5)[:, :cnt]
                            np.subtract(G[:, m:m + cnt], G[:, :cnt], out=sg)
                            v = _dot_any(sg[0])
                        add_to(local, ("mdev", m), v)
                if not advance:
                    break
                if convert:
                    G = G.astype(np.float64)
                    g_int = False
                if h is None:
                    h = buf(G.dtype, 4)[:, :L1]
                    np.add(G[:, :L1], G[:, m:m + L1], out=h)
                # G_2m = (1 + S^m)^2 G_m: two shifted adds, G -> buffer 4 -> buffer 3.
                out = buf(G.dtype, 3)[:, :L2]
                np.add(h[:, :L2], h[:, m:m + L2], out=out)
                G = out
                m *= 2
            if glob_g and G_glob is not None and m == m_g:
                cnt = min(own, G_glob.shape[1] - a, G.shape[1])
                if cnt > 0:
                    G_glob[c:c + 1, a:a + cnt] = G[:, :cnt]

        return local

    # Chunks are independent. (Measured: two worker threads gain nothing here, because
    # the second core of the reference machine is shared and the Python steps between numpy
    # calls hold the GIL; so they run in order.)
    # Each chunk of the input is read once for all its columns; the levels then run one column
    # at a time (measured: a (k, L) block per numpy call spills the cache and is slower).
    for a in range(0, n_rate, chunk):
        own = min(chunk, n_rate - a)
        if compiled:
            # Level 1 of both cascades is the centred rate: rate samples go straight into the
            # first whole-record array, phase samples are differenced first.
            first = D_glob if D_glob is not None else G_glob
            if rate and first is not None:
                level = first[:, a:a + own]
                _rows_into(src, a, a + own, level, centre if src.is_int else None)
            else:
                first = None
                level = level1(a, a + own)
            for arr in (D_glob, G_glob):
                if arr is not None and arr is not first:
                    arr[:, a:a + own] = level
            if strided_ms or noise_ms:
                dec.feed(level)
            continue
        base_all = level1(a, min(a + chunk + halo, n_rate))
        if strided_ms or noise_ms:
            dec.feed(base_all[:, :own])
        for c in range(k):
            for key, v in do_chunk(a, c, base_all).items():
                if key not in acc:
                    acc[key] = np.zeros(k)
                acc[key][c] += v[0]

    for s, ms in wanted.items():
        for m in ms:
            if m > m_s or s in ("adev", "hdev"):
                continue
            key = ("mdev" if s == "tdev" else "oadev" if s == "totdev" else s, m)
            if key not in acc:
                acc[key] = np.zeros(k)
            counts[(s, m)] = _cascade_count(s, m, n_rate)
            values[(s, m)] = acc[key]

    # ---- whole-record levels m_g .. top ----
    for c in range(k):
        if D_glob is not None:
            one: dict[tuple[str, int], NDArray[np.float64]] = {}
            _global_d(D_glob[c:c + 1], m_g, n_rate, wanted, top_d, None, one, counts,
                      compiled=compiled)
            _put_column(values, one, c, k)
        if G_glob is not None:
            one_g: dict[tuple[str, int], NDArray[np.float64]] = {}
            _global_g(G_glob[c:c + 1], m_g, n_rate, mdev_ms, top_g, R, g_stays_int(m_g), one_g,
                      counts, compiled=compiled)
            _put_column(values, one_g, c, k)
    P_stream = _StreamPrefix(src) if stream else None
    if "totdev" in wanted:
        # TOTDEV = the OADEV sum (interior) plus the reflected end terms, read from the prefix
        # sums X built now in the freed D buffer (so the peak stays one record-sized array),
        # or walked on the fly from a streamed record.
        P: _Prefix = P_stream if P_stream is not None else _ArrayPrefix(src, D_store)
        for m in wanted["totdev"]:
            if (("totdev", m)) in values:
                values[("totdev", m)] = _sum_sq_total(P, m, values[("totdev", m)])
    if P_stream is not None:
        rest = {s: {m for m in ms if m > m_s} for s, ms in wanted.items()
                if s not in ("adev", "hdev")}
        rest = {s: ms for s, ms in rest.items() if ms}
        if rest:
            more = _window_sums(src, P_stream, rest, set())
            values.update(more.values)
            counts.update(more.counts)

    sums = dec.finish() if (strided_ms or noise_ms) else {}
    zs: dict[int, NDArray[np.float64] | None] = {}
    for m in noise_ms:
        S = sums.get(m)
        zs[m] = None if S is None else np.divide(S[:, :NOISE_ID_MAX_POINTS], float(m),
                                                  dtype=np.float64)
    for s in ("adev", "hdev"):
        for m in wanted.get(s, set()):
            S = sums[m]
            d = S[:, 1:] - S[:, :-1] if s == "adev" else S[:, 2:] - 2 * S[:, 1:-1] + S[:, :-2]
            values[(s, m)] = _sumsq(d)
            counts[(s, m)] = int(d.shape[1])
    return _Sums(values=values, counts=counts, z=zs)


def _column(src: _Source, c: int) -> _Source:
    """Column ``c`` of a validated source, as a one-column source (no copy of the samples)."""
    sl = slice(c, c + 1)
    return _Source(y=src.y[:, sl], rate_hz=src.rate_hz, data_type=src.data_type,
                   is_int=src.is_int, centre=src.centre[sl], half_range=src.half_range[sl],
                   int_centre=src.int_centre[sl], int_lo=src.int_lo[sl], int_hi=src.int_hi[sl],
                   pages=src.pages)


def _per_column(src: _Source, wanted: dict[str, set[int]], noise_ms: set[int],
                workers: int) -> list[_Sums]:
    """The cascade of each column on its own, on ``workers`` threads (1: in order). Every
    column's arithmetic is the same either way, so the results do not depend on the threads."""
    def one(c: int) -> _Sums:
        return _cascade(_column(src, c), wanted, noise_ms)

    if workers <= 1:
        return [one(c) for c in range(src.k)]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(one, range(src.k)))


def _merge_columns(parts: list[_Sums]) -> _Sums:
    """The sums of one-column cascades, stacked as those of one multi-column cascade."""
    values = {key: np.concatenate([p.values[key] for p in parts]) for key in parts[0].values}
    zs: dict[int, Any] = {}
    for m in parts[0].z:
        rows = [p.z[m] for p in parts]
        zs[m] = None if any(r is None for r in rows) else np.concatenate(rows, axis=0)
    return _Sums(values=values, counts=dict(parts[0].counts), z=zs)


def _put_column(values: dict[tuple[str, int], NDArray[np.float64]],
                one: dict[tuple[str, int], NDArray[np.float64]], c: int, k: int) -> None:
    for key, v in one.items():
        if key not in values or values[key].shape != (k,):
            values[key] = np.zeros(k)
        values[key][c] = v[0]


def _cascade_count(s: str, m: int, n_rate: int) -> int:
    if s == "oadev":
        return n_rate - 2 * m + 1
    if s == "totdev":
        return n_rate - 1
    if s == "ohdev":
        return n_rate - 3 * m + 1
    return n_rate - 3 * m + 2  # mdev, tdev


def _global_d(D: NDArray[Any], m: int, n_rate: int, wanted: dict[str, set[int]], top: int,
              edges: _Prefix | None, values: dict[tuple[str, int], NDArray[np.float64]],
              counts: dict[tuple[str, int], int], *, compiled: bool = False) -> None:
    """OADEV/TOTDEV/OHDEV at levels m .. top on the whole-record D_m, doubled in place.

    ``compiled``: all levels in one sweep of the compiled ``cascade_d`` per row.
    """
    if compiled:
        _global_d_compiled(D, m, n_rate, wanted, top, values, counts)
        return
    k = D.shape[0]
    LD = D.shape[1]
    b1buf = np.empty((k, _BLOCK), dtype=D.dtype)
    b2buf = np.empty((k, _BLOCK), dtype=D.dtype)
    while True:
        here = {s for s, ms in wanted.items() if m in ms}
        advance = 2 * m <= top
        do_oad = bool(here & {"oadev", "totdev"})
        do_oh = "ohdev" in here
        n_oad = LD - m
        n_oh = LD - 2 * m
        acc_oad = np.zeros(k)
        acc_oh = np.zeros(k)
        span = max(n_oad if (do_oad or advance) else 0, n_oh if do_oh else 0)
        # One pass per level: this block's level-m sums, then its doubling to 2m.
        for a in range(0, span, _BLOCK):
            L = min(_BLOCK, span - a)
            if do_oad and a < n_oad:
                lo_ = min(L, n_oad - a)
                b1 = b1buf[:, :lo_]
                np.subtract(D[:, a + m:a + m + lo_], D[:, a:a + lo_], out=b1)
                acc_oad += _sumsq(b1)
            if do_oh and a < n_oh:
                lh = min(L, n_oh - a)
                b2 = b2buf[:, :lh]
                np.subtract(D[:, a + 2 * m:a + 2 * m + lh], D[:, a + m:a + m + lh], out=b2)
                b2 -= D[:, a + m:a + m + lh]
                b2 += D[:, a:a + lh]
                acc_oh += _sumsq(b2)
            if advance and a < n_oad:
                lu = min(L, n_oad - a)
                D[:, a:a + lu] += D[:, a + m:a + m + lu]
        if do_oad:
            if "oadev" in here:
                values[("oadev", m)] = acc_oad
                counts[("oadev", m)] = n_oad
            if "totdev" in here:
                values[("totdev", m)] = acc_oad  # interior; the caller adds the end terms
                counts[("totdev", m)] = n_rate - 1
        if do_oh:
            values[("ohdev", m)] = acc_oh
            counts[("ohdev", m)] = n_oh
        if not advance:
            break
        LD -= m
        m *= 2


def _global_g(G: NDArray[Any], m: int, n_rate: int, ms: set[int], top: int, R: float,
              g_int: bool, values: dict[tuple[str, int], NDArray[np.float64]],
              counts: dict[tuple[str, int], int], *, compiled: bool = False) -> None:
    """MDEV/TDEV at levels m .. top on the whole-record G_m, doubled in place.

    ``compiled``: the levels in sweeps of the compiled ``cascade_g`` per row.
    """
    if compiled:
        _global_g_compiled(G, m, ms, top, R, g_int, values, counts)
        return
    k = G.shape[0]
    LG = G.shape[1]
    bbuf = np.empty((k, _BLOCK), dtype=G.dtype)
    tbuf = np.empty((k, _BLOCK), dtype=G.dtype)
    while True:
        advance = 2 * m <= top
        n_md = LG - m
        acc = np.zeros(k)
        if advance and g_int and not _g_fits_int64(2 * m, R):
            # The next inner sums could leave int64: continue in float64 from the exact
            # integers, converted in place block by block.
            G = _to_float64_in_place(G[:, :LG])
            g_int = False
            bbuf = np.empty((k, _BLOCK))
            tbuf = np.empty((k, _BLOCK))
        n_up = LG - 2 * m if advance else 0
        span = max(n_md if m in ms else 0, n_up)
        for a in range(0, span, _BLOCK):
            L = min(_BLOCK, span - a)
            if m in ms and a < n_md:
                lm = min(L, n_md - a)
                b = bbuf[:, :lm]
                np.subtract(G[:, a + m:a + m + lm], G[:, a:a + lm], out=b)
                acc += _sumsq(b)
            if a < n_up:
                lu = min(L, n_up - a)
                t = tbuf[:, :lu]
                np.add(G[:, a + m:a + m + lu], G[:, a + 2 * m:a + 2 * m + lu], out=t)
                t += G[:, a + m:a + m + lu]
                G[:, a:a + lu] += t
        if m in ms:
            values[("mdev", m)] = acc
            counts[("mdev", m)] = n_md
            values[("tdev", m)] = acc
            counts[("tdev", m)] = n_md
        if not advance:
            break
        LG -= 2 * m
        m *= 2


def _octaves(m: int, top: int) -> list[int]:
    out = []
    while m <= top:
        out.append(m)
        m *= 2
    return out


def _global_d_compiled(D: NDArray[Any], m: int, n_rate: int, wanted: dict[str, set[int]],
                       top: int, values: dict[tuple[str, int], NDArray[np.float64]],
                       counts: dict[tuple[str, int], int]) -> None:
    """:func:`_global_d` by the compiled kernel: levels m .. top of each row in one sweep."""
    assert _compiled is not None
    k, LD = D.shape
    levels = _octaves(m, top)
    oh = "ohdev" in wanted
    sums_d = np.zeros((k, len(levels)))
    sums_h = np.zeros((k, len(levels)))
    for c in range(k):
        d, h = _compiled.cascade_d(D[c], LD, m, len(levels), False, oh)
        sums_d[c], sums_h[c] = d, h
    for i, mm in enumerate(levels):
        here = {s for s, ms in wanted.items() if mm in ms}
        if "oadev" in here:
            values[("oadev", mm)] = sums_d[:, i].copy()
            counts[("oadev", mm)] = LD - mm
        if "totdev" in here:
            values[("totdev", mm)] = sums_d[:, i].copy()  # interior; the caller adds the ends
            counts[("totdev", mm)] = n_rate - 1
        if "ohdev" in here:
            values[("ohdev", mm)] = sums_h[:, i].copy()
            counts[("ohdev", mm)] = LD - 2 * mm
        LD -= mm


def _global_g_compiled(G: NDArray[Any], m: int, ms: set[int], top: int, R: float, g_int: bool,
                       values: dict[tuple[str, int], NDArray[np.float64]],
                       counts: dict[tuple[str, int], int]) -> None:
    """:func:`_global_g` by the compiled kernel: levels m .. top of each row, in one sweep per
    run of integer levels and one per run of float levels (integer G turns float64 before the
    first level whose next inner sums could leave int64, as in :func:`_global_g`)."""
    assert _compiled is not None
    k = G.shape[0]
    levels = _octaves(m, top)
    sums = np.zeros((k, len(levels)))
    for c in range(k):
        row = G[c]
        LG = row.shape[0]
        is_int = g_int
        i = 0
        while i < len(levels):
            j = i
            if is_int:
                while j < len(levels) and not (2 * levels[j] <= top
                                               and not _g_fits_int64(2 * levels[j], R)):
                    j += 1
                if j == i:  # convert now, in place, then go on in float64
                    row = _to_float64_in_place(row[:LG])
                    is_int = False
                    continue
            else:
                j = len(levels)
            last_advances = 2 * levels[j - 1] <= top
            sums[c, i:j] = _compiled.cascade_g(row, LG, levels[i], j - i, last_advances)
            for mm in levels[i:j]:
                LG -= 2 * mm
            i = j
    LG0 = G.shape[1]
    for i, mm in enumerate(levels):
        if mm in ms:
            for s in ("mdev", "tdev"):
                values[(s, mm)] = sums[:, i].copy()
                counts[(s, mm)] = LG0 - mm
        LG0 -= 2 * mm


def _window_sums(src: _Source, P: _Prefix, wanted: dict[str, set[int]],
                 noise_ms: set[int]) -> _Sums:
    """All statistics from windows of the prefix sums (any m; streamed or in memory)."""
    n_phase = src.n_phase
    values: dict[tuple[str, int], NDArray[np.float64]] = {}
    counts: dict[tuple[str, int], int] = {}

    def exact_modified(m: int) -> bool:
        # |inner| <= 2 m^2 R for integer input: keep int64 while that stays below 2^62.
        if not src.is_int:
            return True
        # Phase input: the increments are bounded by the span of x, twice its half range.
        r = float(max(src.half_range.max(), 1.0)) * (2.0 if src.data_type == "phase" else 1.0)
        return float(2 * m * m) * r < _INT64_LIMIT

    oad: dict[int, NDArray[np.float64]] = {}
    for s, ms in wanted.items():
        for m in sorted(ms):
            if s in ("oadev", "totdev"):
                if m not in oad:
                    oad[m] = _sum_sq_overlapping(P, m, 2, n_phase - 2 * m)
                if s == "oadev":
                    values[(s, m)], counts[(s, m)] = oad[m], n_phase - 2 * m
                else:
                    values[(s, m)] = _sum_sq_total(P, m, oad[m])
                    counts[(s, m)] = n_phase - 2
            elif s == "adev":
                values[(s, m)], counts[(s, m)] = _sum_sq_strided(P, m, 2)
            elif s == "hdev":
                values[(s, m)], counts[(s, m)] = _sum_sq_strided(P, m, 3)
            elif s == "ohdev":
                values[(s, m)] = _sum_sq_overlapping(P, m, 3, n_phase - 3 * m)
                counts[(s, m)] = n_phase - 3 * m
            else:  # mdev, tdev share the sums
                other = "tdev" if s == "mdev" else "mdev"
                if (other, m) in values:
                    values[(s, m)], counts[(s, m)] = values[(other, m)], counts[(other, m)]
                else:
                    n_terms = n_phase - 3 * m + 1
                    values[(s, m)] = _sum_sq_modified(P, m, n_terms, exact_modified(m))
                    counts[(s, m)] = n_terms
    zs: dict[int, NDArray[np.float64] | None] = {}
    for m in sorted(noise_ms):
        Xs = P.strided(m, limit=NOISE_ID_MAX_POINTS + 1)
        zs[m] = np.diff(Xs.astype(np.float64), axis=1) / m
    return _Sums(values=values, counts=counts, z=zs)


def compute(samples: ArrayLike, rate_hz: float, *, statistics: Sequence[str] = ("oadev",),
            taus: str | Sequence[float] = "octave", data_type: str = "rate",
            per_decade: int | None = None, stop_ratio: float | dict[str, float] | None = None,
            alpha: int | None = None, ci_level: float = _edf.DEFAULT_CI_LEVEL,
            max_memory_bytes: int = DEFAULT_MAX_MEMORY_BYTES,
            ) -> dict[str, AllanResult | AllanResults]:
    """Several Allan-family statistics of the same record in one pass over the input.

    Parameters are those of :func:`oadev`; ``statistics`` names any of :data:`STATISTICS`, and
    ``stop_ratio`` may be a dict per statistic. Returns ``{statistic: result}``.

    Notes
    -----
    Power-of-two averaging factors (the octave grid) on a record that fits
    ``max_memory_bytes`` go through the doubling cascade of window sums (:func:`_cascade`);
    anything else through cache-blocked windows of the prefix sums, in memory or computed on
    the fly from a memory-mapped input.
    """
    for s in statistics:
        if s not in STATISTICS:
            raise AnalysisError(f"unknown statistic {s!r}; valid: {', '.join(STATISTICS)}")
    if alpha is not None and int(alpha) not in _edf.NOISE_NAMES:
        raise AnalysisError(f"alpha={alpha} must be an integer in -4..2 (or None to identify it)")
    if not 0.0 < ci_level < 1.0:
        raise AnalysisError(f"ci_level={ci_level} must be between 0 and 1 (exclusive)")
    taus, per_decade = _normalise_taus(taus, per_decade)
    src = prepare_source(samples, rate_hz, data_type=data_type)
    n_points = src.n
    n_phase = src.n_phase
    plans: dict[str, tuple[NDArray[np.int64], NDArray[np.float64], str, float]] = {}
    for s in statistics:
        ratio = (stop_ratio.get(s, STOP_RATIOS[s]) if isinstance(stop_ratio, dict)
                 else (STOP_RATIOS[s] if stop_ratio is None else float(stop_ratio)))
        if not ratio > 0:
            raise AnalysisError(f"stop ratio {ratio} for {s} must be > 0")
        m_max = _max_m(s, n_points, n_phase, ratio)
        ms, dropped, note = _tau_grid_m(taus, rate_hz=src.rate_hz, m_max=m_max,
                                       per_decade=per_decade)
        if ms.size == 0:
            absolute = _min_phase_points(s, 1) - (1 if data_type == "rate" else 0)
            need = max(absolute, math.ceil(ratio))
            raise AnalysisError(
                f"record too short for any {s.upper()} tau: {n_points} samples; tau = 1/rate "
                f"needs at least {need} with stop ratio {ratio:g} (N // stop_ratio >= 1), and "
                f"never fewer than {absolute} (stop_ratio=1)"
                + (f"; requested taus {dropped.tolist()} s exceed the largest allowed "
                   f"{m_max / src.rate_hz:g} s" if dropped.size else "")
            )
        plans[s] = (ms, dropped, note, ratio)

    wanted = {s: {int(m) for m in plan[0]} for s, plan in plans.items()}
    every = set().union(*wanted.values())
    noise_ms = every if alpha is None else set()
    need_d = bool(wanted.keys() & {"oadev", "totdev", "ohdev"})
    need_g = bool(wanted.keys() & {"mdev", "tdev"})
    # The cascade keeps whole-record arrays of D (OADEV, TOTDEV, OHDEV) and G (MDEV, TDEV) for
    # each column: all columns at once when they fit the budget, else one column at a time,
    # else (one column alone is too large) the streamed form.
    column_bytes = src.n * 8 * (int(need_d) + int(need_g))
    if all(_is_pow2(m) for m in every):
        fits_all = src.k * column_bytes <= max_memory_bytes
        mapped = src.pages is not None and src.pages.mm is not None
        # With the compiled kernel the columns of an in-memory record run side by side on
        # threads, each through the whole cascade (its compiled loops and most of its numpy
        # copies release the GIL); a memory-mapped record goes through once for all columns
        # (one read of the file). The numpy kernel's many short calls contend for the GIL, so
        # it runs in order (measured slower with threads).
        threaded = _use_compiled() and src.k > 1 and _THREADS > 1 and not mapped and fits_all
        if threaded or (not fits_all and src.k > 1 and column_bytes <= max_memory_bytes):
            workers = min(_THREADS, src.k) if threaded else 1
            sums = _merge_columns(_per_column(src, wanted, noise_ms, workers))
        elif fits_all:
            sums = _cascade(src, wanted, noise_ms)
        else:
            sums = _cascade(src, wanted, noise_ms, stream=True)
    else:
        sums = _window_sums(src, _make_prefix(src, max_memory_bytes), wanted, noise_ms)
    noise = _assign_alpha(sums.z, src.k, alpha) if alpha is None else \
        {m: [(int(alpha), "given")] * src.k for m in every}

    norm = {"adev": 2.0, "oadev": 2.0, "totdev": 2.0, "hdev": 6.0, "ohdev": 6.0}
    results: dict[str, AllanResult | AllanResults] = {}
    for s in statistics:
        ms, dropped, note, ratio = plans[s]
        var = np.zeros((src.k, ms.size))
        nterms = np.zeros(ms.size, dtype=np.int64)
        for j, m in enumerate(int(x) for x in ms):
            n = sums.counts[(s, m)]
            ss = sums.values[(s, m)]
            if s in ("mdev", "tdev"):
                var[:, j] = ss / (2.0 * float(m) ** 4 * n)
            else:
                var[:, j] = ss / (norm[s] * m * m * n)
            nterms[j] = n
        if not np.isfinite(var).all():
            raise AnalysisError(
                f"{s.upper()} overflowed float64: the samples' differences are too large to "
                "square (above ~1e150 in their unit); rescale the samples (e.g. to a smaller "
                "unit) before analysis")
        tau = ms.astype(np.float64) / src.rate_hz
        dev = np.sqrt(np.maximum(var, 0.0))
        if data_type == "phase":
            dev = dev * src.rate_hz  # X = x / tau0
        if s == "tdev":
            dev = dev * tau[None, :] / math.sqrt(3.0)
        cols: list[AllanResult] = []
        for c in range(src.k):
            alphas = np.array([noise[int(m)][c][0] for m in ms], dtype=np.int64)
            sources = tuple(noise[int(m)][c][1] for m in ms)
            edf = np.array([_edf_for(s, int(a), int(m), n_phase, n_points)
                            for a, m in zip(alphas, ms, strict=True)])
            bounds = _edf.chi2_bounds(dev[c], edf, level=ci_level)
            low, high = bounds.low, bounds.high
            cols.append(AllanResult(
                statistic=s, tau=tau, dev=dev[c], n=nterms, edf=edf, ci_low=low, ci_high=high,
                alpha=alphas, alpha_source=sources, ci_level=ci_level, rate_hz=src.rate_hz,
                n_samples=n_points, data_type=data_type, integer_input=src.is_int,
                dropped_tau=dropped,
                dropped_reason=(f"beyond the stop ratio {ratio:g} (largest m = "
                                f"{_max_m(s, n_points, n_phase, ratio)})" if dropped.size else ""),
                stop_ratio=ratio, notes=(note,) if note else (),
            ))
        results[s] = cols[0] if np.ndim(samples) == 1 else AllanResults(tuple(cols))
    if src.pages is not None:
        src.pages.release()
    return results


def _normalise_taus(taus: Any, per_decade: int | None) -> tuple[Any, int | None]:
    """Accept "decadeK" as K log-spaced taus per decade (the perf suite's grid names)."""
    if isinstance(taus, str) and taus.startswith("decade") and taus[6:].isdigit():
        if per_decade is not None:
            raise AnalysisError(f"taus={taus!r} and per_decade={per_decade} both given")
        return "octave", int(taus[6:])
    if isinstance(taus, str) and taus not in TAU_KEYWORDS:
        raise AnalysisError(
            f"unknown tau keyword {taus!r}; valid: {', '.join(TAU_KEYWORDS)}, 'decadeK' (K per "
            "decade), a sequence of taus in seconds, or per_decade=K"
        )
    return taus, per_decade


def _one(stat: str, samples: ArrayLike, rate_hz: float, *, taus: str | Sequence[float],
         data_type: str, per_decade: int | None, stop_ratio: float | None, alpha: int | None,
         ci_level: float, max_memory_bytes: int) -> AllanResult | AllanResults:
    return compute(samples, rate_hz, statistics=(stat,), taus=taus, data_type=data_type,
                   per_decade=per_decade, stop_ratio=stop_ratio, alpha=alpha,
                   ci_level=ci_level, max_memory_bytes=max_memory_bytes)[stat]


_COMMON_DOC = """
    Parameters
    ----------
    samples : array_like, shape (n,) or (n, channels)
        Rate samples (``data_type="rate"``, e.g. °/s or raw counts) or integrated angle
        (``data_type="phase"``, e.g. degrees). Integer arrays are accumulated exactly in int64;
        floats in float64 after removing their mean. Memory-mapped arrays are streamed.
    rate_hz : float
        Sample rate, Hz (> 0).
    taus : {"octave", "decade", "all"} or sequence of float
        Tau grid, or explicit taus in seconds (rounded to multiples of 1/rate_hz). ``"all"``
        costs Theta(N^2).
    data_type : {"rate", "phase"}
    per_decade : int, optional
        K log-spaced averaging factors per decade instead of the keyword grid.
    stop_ratio : float, optional
        Largest m is ``n // stop_ratio``; default the Stable32 ratio of the statistic.
    alpha : int, optional
        Power-law noise exponent for the EDF; default: identified per tau (lag-1 ACF).
    ci_level : float
        Confidence level of ``ci_low``/``ci_high`` (default 0.683).
    max_memory_bytes : int
        Budget for an in-memory prefix-sum array; larger inputs are streamed.

    Returns
    -------
    AllanResult or AllanResults
        ``tau`` (s), ``dev``, ``n`` (terms), ``edf``, ``ci_low``, ``ci_high``; one
        :class:`AllanResult` per column for 2-D input.

    Raises
    ------
    AnalysisError
        Bad samples (empty, NaN/inf, non-numeric), rate <= 0, unknown tau keyword, a record too
        short for any tau.
"""


def oadev(samples: ArrayLike, rate_hz: float, *,
          taus: str | Sequence[float] = "octave", data_type: str = "rate",
          per_decade: int | None = None,
          stop_ratio: float | None = None, alpha: int | None = None,
          ci_level: float = _edf.DEFAULT_CI_LEVEL,
          max_memory_bytes: int = DEFAULT_MAX_MEMORY_BYTES) -> AllanResult | AllanResults:
    return _one("oadev", samples, rate_hz, taus=taus, data_type=data_type,
                per_decade=per_decade, stop_ratio=stop_ratio, alpha=alpha, ci_level=ci_level,
                max_memory_bytes=max_memory_bytes)


def adev(samples: ArrayLike, rate_hz: float, *,
         taus: str | Sequence[float] = "octave", data_type: str = "rate",
         per_decade: int | None = None,
         stop_ratio: float | None = None, alpha: int | None = None,
         ci_level: float = _edf.DEFAULT_CI_LEVEL,
         max_memory_bytes: int = DEFAULT_MAX_MEMORY_BYTES) -> AllanResult | AllanResults:
    return _one("adev", samples, rate_hz, taus=taus, data_type=data_type,
                per_decade=per_decade, stop_ratio=stop_ratio, alpha=alpha, ci_level=ci_level,
                max_memory_bytes=max_memory_bytes)


def mdev(samples: ArrayLike, rate_hz: float, *,
         taus: str | Sequence[float] = "octave", data_type: str = "rate",
         per_decade: int | None = None,
         stop_ratio: float | None = None, alpha: int | None = None,
         ci_level: float = _edf.DEFAULT_CI_LEVEL,
         max_memory_bytes: int = DEFAULT_MAX_MEMORY_BYTES) -> AllanResult | AllanResults:
    return _one("mdev", samples, rate_hz, taus=taus, data_type=data_type,
                per_decade=per_decade, stop_ratio=stop_ratio, alpha=alpha, ci_level=ci_level,
                max_memory_bytes=max_memory_bytes)


def tdev(samples: ArrayLike, rate_hz: float, *,
         taus: str | Sequence[float] = "octave", data_type: str = "rate",
         per_decade: int | None = None,
         stop_ratio: float | None = None, alpha: int | None = None,
         ci_level: float = _edf.DEFAULT_CI_LEVEL,
         max_memory_bytes: int = DEFAULT_MAX_MEMORY_BYTES) -> AllanResult | AllanResults:
    return _one("tdev", samples, rate_hz, taus=taus, data_type=data_type,
                per_decade=per_decade, stop_ratio=stop_ratio, alpha=alpha, ci_level=ci_level,
                max_memory_bytes=max_memory_bytes)


def hdev(samples: ArrayLike, rate_hz: float, *,
         taus: str | Sequence[float] = "octave", data_type: str = "rate",
         per_decade: int | None = None,
         stop_ratio: float | None = None, alpha: int | None = None,
         ci_level: float = _edf.DEFAULT_CI_LEVEL,
         max_memory_bytes: int = DEFAULT_MAX_MEMORY_BYTES) -> AllanResult | AllanResults:
    return _one("hdev", samples, rate_hz, taus=taus, data_type=data_type,
                per_decade=per_decade, stop_ratio=stop_ratio, alpha=alpha, ci_level=ci_level,
                max_memory_bytes=max_memory_bytes)


def ohdev(samples: ArrayLike, rate_hz: float, *,
          taus: str | Sequence[float] = "octave", data_type: str = "rate",
          per_decade: int | None = None,
          stop_ratio: float | None = None, alpha: int | None = None,
          ci_level: float = _edf.DEFAULT_CI_LEVEL,
          max_memory_bytes: int = DEFAULT_MAX_MEMORY_BYTES) -> AllanResult | AllanResults:
    return _one("ohdev", samples, rate_hz, taus=taus, data_type=data_type,
                per_decade=per_decade, stop_ratio=stop_ratio, alpha=alpha, ci_level=ci_level,
                max_memory_bytes=max_memory_bytes)


def totdev(samples: ArrayLike, rate_hz: float, *,
           taus: str | Sequence[float] = "octave", data_type: str = "rate",
           per_decade: int | None = None,
           stop_ratio: float | None = None, alpha: int | None = None,
           ci_level: float = _edf.DEFAULT_CI_LEVEL,
           max_memory_bytes: int = DEFAULT_MAX_MEMORY_BYTES) -> AllanResult | AllanResults:
    return _one("totdev", samples, rate_hz, taus=taus, data_type=data_type,
                per_decade=per_decade, stop_ratio=stop_ratio, alpha=alpha, ci_level=ci_level,
                max_memory_bytes=max_memory_bytes)


oadev.__doc__ = "Overlapping Allan deviation (NIST SP 1065 eq. 14).\n" + _COMMON_DOC
adev.__doc__ = "Non-overlapping Allan deviation (NIST SP 1065 eq. 11).\n" + _COMMON_DOC
mdev.__doc__ = "Modified Allan deviation (NIST SP 1065 eq. 15).\n" + _COMMON_DOC
tdev.__doc__ = "Time deviation, tau MDEV / sqrt(3), in input units x s (SP 1065 eq. 17).\n" \
    + _COMMON_DOC
hdev.__doc__ = "Non-overlapping Hadamard deviation (NIST SP 1065 eq. 18).\n" + _COMMON_DOC
ohdev.__doc__ = "Overlapping Hadamard deviation (NIST SP 1065 eq. 20).\n" + _COMMON_DOC
totdev.__doc__ = "Total deviation by index reflection (NIST SP 1065 eq. 25).\n" + _COMMON_DOC
