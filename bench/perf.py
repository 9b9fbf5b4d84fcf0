"""The speed-against-error suite behind ``bench speed-vs-error``.

Every setting of every estimator costs time and buys (or loses) accuracy. This suite measures both
on seeded synthetic data whose noise coefficients are known, so each row carries

* ``time_s``: the median wall time of several runs (the spread of the runs is kept too);
* ``error_vs_truth``: the relative error against the known coefficients of the synthesised noise
  (white rate noise N, flicker B, rate random walk K; IEEE Std 952-1997 Annex C);
* ``error_vs_reference``: the relative error against an exact reference on the same data (integer
  accumulation of the raw counts with exact sums, see :func:`exact_oadev_counts`), where one
  exists.

Groups of rows:

``adev_tau_grid``
    Overlapping Allan deviation on the octave grid, 4, 10 and 20 points per decade and every
    averaging factor ("all", only on short records: it costs O(n²)).
``adev_accumulation``
    Raw integer counts (accumulated exactly) against float64 and float32 physical values, on the
    hard case of a rate offset near full scale (400 °/s) where float cumulative sums lose digits.
``adev_overlap``
    Overlapping against non-overlapping Allan deviation: time, and error against the analytic
    σ(τ) of white noise (NIST SP 1065: overlapping estimates have more degrees of freedom).
``adev_axes``
    The three gyro axes in one call against three calls.
``noise_terms``
    N, B and K identified by the noise-term fit against their true values, as a function of the
    record length, with the time to compute them.
``welch_rnd``
    Welch segment length against the error and the spread of the rate-noise-density estimate.
``budget_vibration``
    The budget's vibration integral: grid or tolerance against error (rows from
    :mod:`bench.budget`).
``peer_allantools``
    AllanTools' ``oadev`` on the same data, when it is installed.
"""

from __future__ import annotations

import importlib
import math
import platform
import statistics
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from bench.errors import BenchError
from bench.report import format_number, format_table

T = TypeVar("T")

#: Gyro 32-bit output resolution of the ADIS16488A, °/s per LSB (0.02 °/s / 2^16; datasheet
#: output data registers, cross-checked with the Linux adis16480 chip table).
GYRO_LSB_DPS = 0.02 / 65536.0

#: Sample rate of the synthetic records, Hz. Lower than the device's 2460 SPS (as after DEC_RATE
#: averaging) so that 1e4–1e7 samples span 17 min – 12 days and reach the bias-instability and
#: rate-random-walk regions; the cost of every estimator depends on the sample count only.
SYNTH_RATE_HZ = 10.0

#: True noise coefficients of the synthetic records: ADIS16488A-like N and B (data sheet front
#: page: 0.26 °/√h ARW, 5.1 °/h in-run bias stability) and a K chosen so that the rate random walk
#: meets the flicker floor near τ = 3000 s.
TRUE_N_DPS_RTS = 0.26 / 60.0
TRUE_B_DPS = 5.1 / 3600.0
TRUE_K_DPS_RTS = 0.664 * TRUE_B_DPS / math.sqrt(3000.0 / 3.0)


class PerfError(BenchError, RuntimeError):
    """The suite could not run a measurement (missing estimator, failed check)."""


@dataclass
class PerfRow:
    """One measured setting.

    ``error`` is the row's headline error (``error_vs_truth`` when the truth is known, else
    ``error_vs_reference``), a relative error (dimensionless, 0.01 = 1 %).
    """

    group: str
    name: str
    setting: str
    n_samples: int
    time_s: float
    time_runs: int
    time_spread_s: float
    error: float
    error_vs_truth: float | None
    error_vs_reference: float | None
    error_metric: str
    extra: dict[str, Any] = field(default_factory=dict)

    def note(self) -> str:
        """A short note from ``extra``: the figures a row's group needs beside its error."""
        x = self.extra
        if self.group == "welch_rnd":
            return f"bias {x['bias']:+.2%}, spread {x['spread']:.2%} ({x['seeds']} seeds)"
        if self.group in ("adev_tau_grid", "peer_allantools") and "n_taus" in x:
            fit = x.get("fit_errors") or {}
            # 1.0 exactly is how _errors_of_fit marks a term the fit did not identify
            terms = ", ".join(f"{k} {'-' if v == 1.0 else f'{v:.1%}'}" for k, v in fit.items())
            return f"{x['n_taus']} taus" + (f"; {terms}" if terms else "")
        if self.group == "noise_terms":
            return "not identified" if self.error == 1.0 else ""
        if self.group == "budget_vibration" and "n_evaluations" in x:
            return f"{x['n_evaluations']} evaluations"
        return ""

    def to_json(self) -> dict[str, Any]:
        return {
            "group": self.group, "name": self.name, "setting": self.setting,
            "n_samples": self.n_samples, "time_s": self.time_s, "time_runs": self.time_runs,
            "time_spread_s": self.time_spread_s, "error": self.error,
            "error_vs_truth": self.error_vs_truth, "error_vs_reference": self.error_vs_reference,
            "error_metric": self.error_metric, "extra": self.extra,
        }


@dataclass
class Recommendation:
    """A default the suite recommends, and why (from the measured rows)."""

    topic: str
    setting: str
    reason: str

    def to_json(self) -> dict[str, str]:
        return {"topic": self.topic, "setting": self.setting, "reason": self.reason}


@dataclass
class PerfReport:
    """The rows, the recommendations, and what the numbers came from."""

    rows: list[PerfRow]
    recommendations: list[Recommendation]
    quick: bool
    seed: int
    elapsed_s: float
    environment: dict[str, Any]
    left_out: list[str]
    truth: dict[str, float]

    def to_json(self) -> dict[str, Any]:
        return {
            "suite": "speed-vs-error",
            "quick": self.quick,
            "seed": self.seed,
            "elapsed_s": self.elapsed_s,
            "environment": self.environment,
            "truth": self.truth,
            "rows": [r.to_json() for r in self.rows],
            "recommendations": [r.to_json() for r in self.recommendations],
            "left_out": self.left_out,
        }

    def format_table(self) -> str:
        """The rows as a text table, then the recommendations."""
        headers = ["group", "setting", "samples", "time_s", "error", "vs truth", "vs ref", "note"]
        rows = [[r.group, r.setting, r.n_samples, r.time_s, r.error, r.error_vs_truth,
                 r.error_vs_reference, r.note()] for r in self.rows]
        text = [format_table(headers, rows, digits=3)]
        if self.recommendations:
            text.append("")
            text.append("recommended defaults:")
            text.extend(f"  {r.topic}: {r.setting} - {r.reason}" for r in self.recommendations)
        if self.left_out:
            text.append("")
            text.append("left out:")
            text.extend(f"  {x}" for x in self.left_out)
        return "\n".join(text)

    def format_markdown(self) -> str:
        """The rows as a Markdown table (for the README)."""
        head = ("| group | setting | samples | time (s) | error | vs truth | vs exact | note |\n"
                "|---|---|---:|---:|---:|---:|---:|---|")
        lines = [head]
        for r in self.rows:
            cells = [format_number(r.time_s, digits=3), format_number(r.error, digits=2),
                     format_number(r.error_vs_truth, digits=2),
                     format_number(r.error_vs_reference, digits=2)]
            lines.append(f"| {r.group} | {r.setting} | {r.n_samples:.0e} | " + " | ".join(cells)
                         + f" | {r.note()} |")
        if self.recommendations:
            lines.append("")
            lines.append("Recommended defaults, from these rows:")
            lines.append("")
            lines.extend(f"- **{r.topic}**: {r.setting}. {r.reason[:1].upper()}{r.reason[1:]}."
                         for r in self.recommendations)
        if self.left_out:
            lines.append("")
            lines.extend(f"Left out: {x}." for x in self.left_out)
        return "\n".join(lines)


@dataclass(frozen=True)
class SuiteConfig:
    """Sizes and repetitions of one run of the suite."""

    quick: bool
    runs: int
    tau_grid_sizes: tuple[int, ...]
    all_taus_size: int
    accumulation_size: int
    overlap_size: int
    overlap_seeds: int
    axes_size: int
    record_lengths: tuple[int, ...]
    welch_size: int
    welch_seeds: int
    welch_npersegs: tuple[int, ...]

    @classmethod
    def preset(cls, *, quick: bool, max_samples: int | None = None,
               runs: int | None = None) -> SuiteConfig:
        """The quick (< 1 min) or full (< 10 min) preset, optionally capped at ``max_samples``."""
        if quick:
            cfg = cls(quick=True, runs=3, tau_grid_sizes=(100_000, 1_000_000), all_taus_size=5_000,
                      accumulation_size=1_000_000, overlap_size=200_000, overlap_seeds=3,
                      axes_size=200_000, record_lengths=(10_000, 100_000, 1_000_000),
                      welch_size=200_000, welch_seeds=3,
                      welch_npersegs=(256, 1024, 4096, 16384))
        else:
            cfg = cls(quick=False, runs=5, tau_grid_sizes=(100_000, 1_000_000, 10_000_000),
                      all_taus_size=10_000, accumulation_size=10_000_000, overlap_size=1_000_000,
                      overlap_seeds=5, axes_size=1_000_000,
                      record_lengths=(10_000, 100_000, 1_000_000, 10_000_000),
                      welch_size=1_000_000, welch_seeds=5,
                      welch_npersegs=(256, 1024, 4096, 16384, 65536))
        if max_samples is not None:
            if max_samples < 1000:
                raise PerfError(f"max_samples must be >= 1000, got {max_samples}")

            def cap(n: int) -> int:
                return min(n, max_samples)

            def caps(ns: Iterable[int]) -> tuple[int, ...]:
                return tuple(sorted({cap(n) for n in ns}))

            cfg = cls(quick=cfg.quick, runs=cfg.runs, tau_grid_sizes=caps(cfg.tau_grid_sizes),
                      all_taus_size=cap(cfg.all_taus_size),
                      accumulation_size=cap(cfg.accumulation_size),
                      overlap_size=cap(cfg.overlap_size), overlap_seeds=cfg.overlap_seeds,
                      axes_size=cap(cfg.axes_size), record_lengths=caps(cfg.record_lengths),
                      welch_size=cap(cfg.welch_size), welch_seeds=cfg.welch_seeds,
                      welch_npersegs=tuple(n for n in cfg.welch_npersegs
                                           if n <= cap(cfg.welch_size) // 8) or (256,))
        if runs is not None:
            if runs < 1:
                raise PerfError(f"runs must be >= 1, got {runs}")
            cfg = SuiteConfig(**{**cfg.__dict__, "runs": runs})
        return cfg


# --- synthetic noise with known coefficients ----------------------------------------------------
def synth_rate_noise(
    n: int,
    *,
    rate_hz: float,
    arw_dps_rts: float,
    bias_instability_dps: float,
    rrw_dps_per_rts: float,
    seed: int,
    offset_dps: float = 0.0,
    flicker_taps: int = 1 << 20,
) -> npt.NDArray[np.float64]:
    """Rate samples (°/s) with white, flicker and random-walk noise of known coefficients.

    * white: per-sample σ = N·√f_s, so σ²(τ) = N²/τ (IEEE Std 952 two-sided S = N²);
    * flicker: Kasdin–Walter 1/f filter (h₀ = 1, h_k = h_{k−1}(k − ½)/k) driven by white noise of
      σ = B, which gives the flat Allan floor 0.664·B (N. J. Kasdin and T. Walter, 1992; checked
      here to 0.664–0.68·B over 8–8192 samples);
      the filter is truncated at ``flicker_taps`` samples, so the floor holds up to that length;
    * rate random walk: cumulative sum of steps of σ = K·√τ₀, so σ²(τ) = K²τ/3.

    Parameters
    ----------
    n:
        Number of samples.
    rate_hz:
        Sample rate f_s, Hz (τ₀ = 1/f_s).
    arw_dps_rts, bias_instability_dps, rrw_dps_per_rts:
        N in °/√s, B in °/s, K in °/s/√s (0 leaves a component out).
    seed:
        Seed of the generator: the same seed gives the same record.
    offset_dps:
        A constant rate added to every sample, °/s.
    flicker_taps:
        Length of the truncated flicker filter, samples.

    Returns
    -------
    ndarray
        ``(n,)`` float64 rate samples, °/s.
    """
    from scipy.signal import oaconvolve

    rng = np.random.default_rng(seed)
    tau0 = 1.0 / rate_hz
    # In place where possible: a 1e7-sample record is 80 MB per array.
    out = rng.standard_normal(n)
    out *= arw_dps_rts * math.sqrt(rate_hz)
    out += offset_dps  # (offset + white) + flicker + walk, in that order of rounding
    taps = min(n, flicker_taps)
    k = np.arange(1, taps, dtype=np.float64)
    h = np.concatenate(([1.0], np.cumprod((k - 0.5) / k)))
    drive = rng.standard_normal(n)
    drive *= bias_instability_dps
    out += oaconvolve(drive, h, mode="full")[:n]
    drive = rng.standard_normal(n)
    drive *= rrw_dps_per_rts * math.sqrt(tau0)
    np.cumsum(drive, out=drive)
    out += drive
    del drive
    return out


def to_counts(
    rate_dps: npt.NDArray[np.float64], lsb_dps: float = GYRO_LSB_DPS
) -> npt.NDArray[np.int64]:
    """Quantise to signed 32-bit output counts (round to nearest, saturate at the int32 range)."""
    counts = np.rint(rate_dps / lsb_dps)
    return np.clip(counts, -(2**31), 2**31 - 1).astype(np.int64)


# --- exact reference ----------------------------------------------------------------------------
def _exact_sum_squares(d: npt.NDArray[np.int64]) -> int:
    """Σd² of int64 values exactly (Python int), in vectorised int64 pieces.

    With d = h·2¹⁶ + l (0 ≤ l < 2¹⁶), d² = h²·2³² + 2hl·2¹⁶ + l²; for |d| < 2³¹ every partial
    sum of up to 2²⁸ terms fits in int64, so nothing is rounded. Chunks of 2²² keep the
    temporaries small (32 MB each).
    """
    if d.size == 0:
        return 0
    if int(np.max(np.abs(d))) >= 2**31:
        # Rare (huge second differences): exact per element in Python integers.
        return sum(int(v) * int(v) for v in d.tolist())
    total = 0
    for start in range(0, d.size, 1 << 22):
        part = d[start:start + (1 << 22)]
        h = part >> 16
        lo = part & 0xFFFF
        total += (int(np.sum(h * h)) << 32) + (int(np.sum(2 * h * lo)) << 16) + int(np.sum(lo * lo))
    return total


def exact_oadev_counts(
    counts: npt.ArrayLike,
    m: int,
    *,
    overlapping: bool = True,
) -> float:
    """Allan deviation of integer rate samples at averaging factor ``m``, exact before rounding.

    σ²(mτ₀) = Σ (x_{i+2m} − 2x_{i+m} + x_i)² / (2 m² (N − 2m)) over the phase x = [0, cumsum(y)]
    with N = n + 1 points (NIST SP 1065, the overlapping Allan variance from phase data, here in
    rate units); the non-overlapping form takes
    every m-th term. The phase and the second differences are exact integers, the sum of squares
    is an exact Python integer and the division is correctly rounded, so the only rounding is
    the final square root. Result in counts (multiply by the LSB for physical units).

    Parameters
    ----------
    counts:
        Integer rate samples (raw output counts).
    m:
        Averaging factor, 1 ≤ m ≤ n/2 (τ = m·τ₀).
    overlapping:
        Overlapping (OADEV) or non-overlapping (ADEV) estimator.

    Raises
    ------
    PerfError
        Non-integer samples or an ``m`` outside the record.
    """
    y = np.asarray(counts)
    if y.dtype.kind not in "iu":
        raise PerfError(f"exact reference needs integer counts, got dtype {y.dtype}")
    n = y.size
    if m < 1 or 2 * m > n:
        raise PerfError(f"averaging factor m={m} needs 1 <= m <= n/2 = {n // 2}")
    x = np.concatenate(([0], np.cumsum(y.astype(np.int64))))
    d = x[2 * m:] - 2 * x[m:-m] + x[:-2 * m]
    if not overlapping:
        d = d[::m]
    s = _exact_sum_squares(d)
    denom = 2 * m * m * d.size
    return math.sqrt(s / denom)  # int / int is correctly rounded in Python


def _rel_err_vs_reference(dev: npt.ArrayLike, ref: npt.ArrayLike) -> float:
    a = np.asarray(dev, dtype=np.float64)
    b = np.asarray(ref, dtype=np.float64)
    return float(np.max(np.abs(a / b - 1.0)))


# --- timing -------------------------------------------------------------------------------------
@dataclass
class Timed:
    """Median wall time of ``runs`` calls, their spread (max − min), and the last result."""

    median_s: float
    spread_s: float
    runs: int
    result: Any


def timed(fn: Callable[[], T], *, runs: int) -> Timed:
    """Call ``fn`` ``runs`` times; return the median time (perf_counter) and the last result."""
    times = []
    result: Any = None
    for _ in range(runs):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return Timed(statistics.median(times), max(times) - min(times), runs, result)


# --- estimator adapters -------------------------------------------------------------------------
def _analysis() -> Any:
    try:
        return importlib.import_module("bench.analysis")
    except ImportError as exc:
        raise PerfError(f"bench.analysis is not available: {exc}") from exc


def _taus_of(result: Any, rate_hz: float) -> npt.NDArray[np.int64]:
    return np.rint(np.asarray(result.tau, dtype=np.float64) * rate_hz).astype(np.int64)


def _fit_errors(result: Any) -> dict[str, float]:
    """Relative errors of the fitted N, B, K against the truth (1.0 when a term is not found).

    ``result`` is an Allan result in °/s.
    """
    return _errors_of_fit(_analysis().fit_noise_terms(result))


def _errors_of_fit(fit: Any) -> dict[str, float]:
    truth = {"N": TRUE_N_DPS_RTS, "B": TRUE_B_DPS, "K": TRUE_K_DPS_RTS}
    out = {}
    for key, true in truth.items():
        term = fit.terms.get(key)
        value = None if term is None or not term.identifiable else term.value
        if value is None or not math.isfinite(value) or value <= 0:
            out[key] = 1.0  # not identified: counted as a 100 % error
        else:
            out[key] = abs(value / true - 1.0)
    return out


#: Tau grids measured, with the options of ``bench.analysis.oadev`` that give each.
TAU_GRIDS: dict[str, dict[str, Any]] = {
    "octave": {"taus": "octave"},
    "decade4": {"per_decade": 4},
    "decade10": {"per_decade": 10},
    "decade20": {"per_decade": 20},
    "all": {"taus": "all"},
}


# --- the suite ----------------------------------------------------------------------------------
class _Suite:
    def __init__(self, cfg: SuiteConfig, *, seed: int,
                 on_stage: Callable[[str], None] | None) -> None:
        self.cfg = cfg
        self.seed = seed
        self.rows: list[PerfRow] = []
        self.left_out: list[str] = []
        self._stage = on_stage or (lambda _msg: None)
        self._cache: dict[tuple[Any, ...], npt.NDArray[np.int64]] = {}

    # data
    def counts(self, n: int, *, seed_offset: int = 0, offset_dps: float = 0.0,
               white_only: bool = False) -> npt.NDArray[np.int64]:
        key = (n, seed_offset, offset_dps, white_only)
        if key not in self._cache:
            rate = synth_rate_noise(
                n, rate_hz=SYNTH_RATE_HZ, arw_dps_rts=TRUE_N_DPS_RTS,
                bias_instability_dps=0.0 if white_only else TRUE_B_DPS,
                rrw_dps_per_rts=0.0 if white_only else TRUE_K_DPS_RTS,
                seed=self.seed + seed_offset, offset_dps=offset_dps)
            self._cache[key] = to_counts(rate)
        return self._cache[key]

    def drop_data(self) -> None:
        self._cache.clear()

    def add(self, row: PerfRow) -> None:
        for name in ("time_s", "error"):
            value = getattr(row, name)
            if not (isinstance(value, float) and math.isfinite(value)):
                raise PerfError(f"row {row.group}/{row.setting}: {name} is not finite ({value!r})")
        self.rows.append(row)

    def reference(self, counts: npt.NDArray[np.int64], ms: Iterable[int], *,
                  overlapping: bool = True) -> npt.NDArray[np.float64]:
        return np.array([exact_oadev_counts(counts, int(m), overlapping=overlapping) * GYRO_LSB_DPS
                         for m in ms])

    # groups
    def tau_grids(self) -> None:
        an = _analysis()
        sizes = sorted({*self.cfg.tau_grid_sizes, self.cfg.all_taus_size})
        for n in sizes:
            counts = self.counts(n)
            for grid in TAU_GRIDS:
                if grid == "all" and n > self.cfg.all_taus_size:
                    continue
                self._stage(f"Allan deviation, taus={grid}, {n:.0e} samples")
                runs = self.cfg.runs if n < 5_000_000 else min(self.cfg.runs, 3)
                t = timed(partial(an.oadev, counts, SYNTH_RATE_HZ, **TAU_GRIDS[grid]),
                          runs=runs)
                res = t.result
                ms = _taus_of(res, SYNTH_RATE_HZ)
                dev_dps = np.asarray(res.dev, dtype=np.float64) * GYRO_LSB_DPS
                # The exact reference costs O(n) per tau: check at most 40 of them, spread out.
                pick = np.unique(np.linspace(0, ms.size - 1, min(ms.size, 40)).astype(int))
                ref = self.reference(counts, ms[pick])
                err_ref = _rel_err_vs_reference(dev_dps[pick], ref)
                errs = _fit_errors(_scaled(res, GYRO_LSB_DPS))
                self.add(PerfRow(
                    group="adev_tau_grid", name="oadev", setting=f"taus={grid}", n_samples=n,
                    time_s=t.median_s, time_runs=t.runs, time_spread_s=t.spread_s,
                    error=max(errs.values()), error_vs_truth=max(errs.values()),
                    error_vs_reference=err_ref,
                    error_metric="max relative error of fitted N, B, K vs truth",
                    extra={"n_taus": int(ms.size), "fit_errors": errs,
                           "reference_taus_checked": int(pick.size)}))
        big = [n for n in sizes if n > self.cfg.all_taus_size]
        if big:
            self.left_out.append(
                f"taus=all on {', '.join(f'{n:.0e}' for n in big)} samples: it costs O(n^2) "
                f"(measured up to {self.cfg.all_taus_size:.0e} samples)")

    def accumulation(self) -> None:
        an = _analysis()
        n = self.cfg.accumulation_size
        # Hard cases: (1) the synthetic gyro on a 400 °/s rate offset (near the ±450 °/s range),
        # where a float cumulative sum loses digits the integer path keeps; (2) a still, quiet
        # output of 2 LSB rms on a 449 °/s offset: float32 resolves 449 °/s only to 3e-5 °/s,
        # a hundred times the noise.
        rng = np.random.default_rng(self.seed + 2)
        quiet = np.rint(449.0 / GYRO_LSB_DPS + 2.0 * rng.standard_normal(n)).astype(np.int64)
        cases = [("400 deg/s offset", self.counts(n, seed_offset=1, offset_dps=400.0), True),
                 ("2 LSB noise on 449 deg/s", quiet, False)]
        for case, counts, fit in cases:
            values64 = counts.astype(np.float64) * GYRO_LSB_DPS
            values32 = values64.astype(np.float32)
            variants: list[tuple[str, Any, float]] = [
                ("int64 counts (exact)", counts, GYRO_LSB_DPS),
                ("float64 deg/s", values64, 1.0),
                ("float32 deg/s", values32, 1.0),
            ]
            ref: npt.NDArray[np.float64] | None = None
            for label, data, scale in variants:
                self._stage(f"Allan deviation accumulation: {label}, {case}, {n:.0e} samples")
                t = timed(partial(an.oadev, data, SYNTH_RATE_HZ, taus="octave"),
                          runs=self.cfg.runs if n < 5_000_000 else min(self.cfg.runs, 3))
                res = t.result
                ms = _taus_of(res, SYNTH_RATE_HZ)
                if ref is None:
                    ref = self.reference(counts, ms)
                dev = np.asarray(res.dev, dtype=np.float64) * scale
                err = _rel_err_vs_reference(dev, ref)
                errs = _fit_errors(_scaled(res, scale)) if fit else {}
                self.add(PerfRow(
                    group="adev_accumulation", name="oadev", setting=f"{label}, {case}",
                    n_samples=n, time_s=t.median_s, time_runs=t.runs, time_spread_s=t.spread_s,
                    error=err, error_vs_truth=max(errs.values()) if errs else None,
                    error_vs_reference=err,
                    error_metric=f"max relative error vs exact integer reference ({case})",
                    extra={"case": case, "fit_errors": errs}))

    def overlap(self) -> None:
        an = _analysis()
        n = self.cfg.overlap_size
        sigma = TRUE_N_DPS_RTS * math.sqrt(SYNTH_RATE_HZ)
        estimators = [("overlapping (oadev)", "oadev", True),
                      ("non-overlapping (adev)", "adev", False)]
        for label, fname, overlapping in estimators:
            fn = getattr(an, fname, None)
            if fn is None:
                self.left_out.append(f"{label}: bench.analysis has no {fname}()")
                continue
            self._stage(f"Allan deviation {label}, {n:.0e} samples x {self.cfg.overlap_seeds}")
            rel: list[float] = []
            ref_err = 0.0
            times: list[Timed] = []
            for s in range(self.cfg.overlap_seeds):
                counts = self.counts(n, seed_offset=100 + s, white_only=True)
                t = timed(partial(fn, counts, SYNTH_RATE_HZ, taus="octave"),
                          runs=self.cfg.runs if s == 0 else 1)
                times.append(t)
                res = t.result
                tau = np.asarray(res.tau, dtype=np.float64)
                dev = np.asarray(res.dev, dtype=np.float64) * GYRO_LSB_DPS
                # White noise: σ(τ) = σ_sample/√(f_s τ), the analytic Allan deviation.
                truth = sigma / np.sqrt(SYNTH_RATE_HZ * tau)
                keep = tau <= tau.max() / 4  # the last points rest on 1-3 terms
                rel.extend((dev[keep] / truth[keep] - 1.0).tolist())
                if s == 0:
                    ms = _taus_of(res, SYNTH_RATE_HZ)
                    ref = self.reference(counts, ms, overlapping=overlapping)
                    ref_err = _rel_err_vs_reference(dev, ref)
            rms = float(np.sqrt(np.mean(np.square(rel))))
            self.add(PerfRow(
                group="adev_overlap", name=fname, setting=label, n_samples=n,
                time_s=times[0].median_s, time_runs=times[0].runs,
                time_spread_s=times[0].spread_s, error=rms, error_vs_truth=rms,
                error_vs_reference=ref_err,
                error_metric=(f"rms relative error vs analytic white-noise sigma(tau), "
                              f"{self.cfg.overlap_seeds} seeds"),
                extra={"seeds": self.cfg.overlap_seeds, "points": len(rel)}))

    def axes(self) -> None:
        an = _analysis()
        n = self.cfg.axes_size
        cols = np.stack([self.counts(n, seed_offset=200 + a) for a in range(3)], axis=1)
        self._stage(f"Allan deviation, three axes, {n:.0e} samples each")
        together = timed(lambda: an.oadev(cols, SYNTH_RATE_HZ, taus="octave"), runs=self.cfg.runs)
        apart = timed(lambda: [an.oadev(np.ascontiguousarray(cols[:, a]), SYNTH_RATE_HZ,
                                        taus="octave") for a in range(3)], runs=self.cfg.runs)
        res_t = together.result
        per_col = res_t if isinstance(res_t, list | tuple) else _columns(res_t)
        errs_t = []
        errs_a = []
        for a in range(3):
            ms = _taus_of(apart.result[a], SYNTH_RATE_HZ)
            pick = ms[:: max(1, ms.size // 8)]
            ref = self.reference(np.ascontiguousarray(cols[:, a]), pick)
            dev_a = np.asarray(apart.result[a].dev, dtype=np.float64)[:: max(1, ms.size // 8)]
            dev_t = np.asarray(per_col[a].dev, dtype=np.float64)[:: max(1, ms.size // 8)]
            errs_a.append(_rel_err_vs_reference(dev_a * GYRO_LSB_DPS, ref))
            errs_t.append(_rel_err_vs_reference(dev_t * GYRO_LSB_DPS, ref))
        for label, t, errs in (("3 axes in one call", together, errs_t),
                               ("3 calls, one axis each", apart, errs_a)):
            self.add(PerfRow(
                group="adev_axes", name="oadev", setting=label, n_samples=n,
                time_s=t.median_s, time_runs=t.runs, time_spread_s=t.spread_s,
                error=max(errs), error_vs_truth=None, error_vs_reference=max(errs),
                error_metric="max relative error vs exact integer reference, 3 axes",
                extra={"axes": 3}))

    def noise_terms(self) -> None:
        an = _analysis()
        for n in self.cfg.record_lengths:
            counts = self.counts(n, seed_offset=300)
            self._stage(f"noise terms N, B, K from {n:.0e} samples ({n / SYNTH_RATE_HZ:.0f} s)")

            def work(c: npt.NDArray[np.int64] = counts) -> Any:
                res = an.oadev(c, SYNTH_RATE_HZ, taus="octave")
                return res, an.fit_noise_terms(_scaled(res, GYRO_LSB_DPS))

            t = timed(work, runs=self.cfg.runs if n < 5_000_000 else min(self.cfg.runs, 3))
            errs = _errors_of_fit(t.result[1])
            for term, err in errs.items():
                self.add(PerfRow(
                    group="noise_terms", name=f"fit {term}",
                    setting=f"{term}, {n / SYNTH_RATE_HZ:g} s",
                    n_samples=n, time_s=t.median_s, time_runs=t.runs, time_spread_s=t.spread_s,
                    error=err, error_vs_truth=err, error_vs_reference=None,
                    error_metric=f"relative error of fitted {term} vs truth (1 = not identified)",
                    extra={"record_s": n / SYNTH_RATE_HZ, "term": term}))

    def welch(self) -> None:
        an = _analysis()
        psd = importlib.import_module("bench.analysis.psd")
        n = self.cfg.welch_size
        rnd_true = math.sqrt(2.0) * TRUE_N_DPS_RTS  # one-sided S = 2N² (IEEE 952: two-sided N²)
        del an
        for nperseg in self.cfg.welch_npersegs:
            self._stage(f"Welch PSD, nperseg={nperseg}, {n:.0e} samples x {self.cfg.welch_seeds}")
            rel = []
            first: Timed | None = None
            for s in range(self.cfg.welch_seeds):
                values = self.counts(n, seed_offset=400 + s).astype(np.float64) * GYRO_LSB_DPS

                def work(v: npt.NDArray[np.float64] = values, k: int = nperseg) -> Any:
                    p = psd.welch_psd(v, SYNTH_RATE_HZ, nperseg=k)
                    return psd.rate_noise_density(p)

                t = timed(work, runs=self.cfg.runs if s == 0 else 1)
                first = first or t
                rel.append(float(t.result.rnd) / rnd_true - 1.0)
            arr = np.asarray(rel)
            rms = float(np.sqrt(np.mean(arr**2)))
            if first is None:
                raise PerfError("welch_rnd needs at least one seed")
            self.add(PerfRow(
                group="welch_rnd", name="welch_psd+rate_noise_density",
                setting=f"nperseg={nperseg}",
                n_samples=n, time_s=first.median_s, time_runs=first.runs,
                time_spread_s=first.spread_s, error=rms, error_vs_truth=rms,
                error_vs_reference=None,
                error_metric=(f"rms relative error of RND vs truth over "
                              f"{self.cfg.welch_seeds} seeds"),
                extra={"bias": float(arr.mean()), "spread": float(arr.std(ddof=1))
                       if arr.size > 1 else 0.0, "seeds": int(arr.size)}))

    def budget(self) -> None:
        from bench.budget.terms import vibration_error_table

        self._stage("budget vibration integral: grid and tolerance")
        for r in vibration_error_table():
            self.add(PerfRow(
                group="budget_vibration", name=r.method, setting=f"{r.method}: {r.setting}",
                n_samples=int(r.n_evaluations), time_s=float(r.time_us) * 1e-6, time_runs=5,
                time_spread_s=0.0, error=float(r.rel_error), error_vs_truth=None,
                error_vs_reference=float(r.rel_error),
                error_metric="relative error of the case-study filtered g^2 vs closed form",
                extra={"value_g2": float(r.value_g2), "n_evaluations": int(r.n_evaluations)}))

    def allantools(self) -> None:
        try:
            import allantools
        except ImportError:
            self.left_out.append("AllanTools peer rows: allantools is not installed")
            return
        for n in self.cfg.tau_grid_sizes:
            counts = self.counts(n)
            values = counts.astype(np.float64) * GYRO_LSB_DPS
            self._stage(f"AllanTools oadev (peer), {n:.0e} samples")
            t = timed(partial(allantools.oadev, values, rate=SYNTH_RATE_HZ, data_type="freq",
                              taus="octave"),
                      runs=self.cfg.runs if n < 5_000_000 else min(self.cfg.runs, 3))
            taus, dev = np.asarray(t.result[0]), np.asarray(t.result[1])
            ms = np.rint(taus * SYNTH_RATE_HZ).astype(np.int64)
            pick = np.unique(np.linspace(0, ms.size - 1, min(ms.size, 40)).astype(int))
            ref = self.reference(counts, ms[pick])
            err = _rel_err_vs_reference(dev[pick], ref)
            self.add(PerfRow(
                group="peer_allantools", name="allantools.oadev",
                setting=f"allantools {getattr(allantools, '__version__', '?')} taus=octave",
                n_samples=n, time_s=t.median_s, time_runs=t.runs, time_spread_s=t.spread_s,
                error=err, error_vs_truth=None, error_vs_reference=err,
                error_metric="max relative error vs exact integer reference",
                extra={"n_taus": int(ms.size)}))


def _columns(result: Any) -> list[Any]:
    """Per-column views of a 2-D Allan result (dev of shape (taus, 3) or (3, taus))."""
    dev = np.asarray(result.dev)
    if dev.ndim == 1:
        raise PerfError("a 3-column oadev call returned a 1-D result")
    tau = np.asarray(result.tau)
    cols = dev.T if dev.shape[0] == tau.size else dev

    @dataclass
    class _Col:
        tau: Any
        dev: Any

    return [_Col(tau, cols[a]) for a in range(cols.shape[0])]


def _scaled(result: Any, scale: float) -> Any:
    """An Allan result in physical units (``dev``, ``ci_low``, ``ci_high`` times ``scale``)."""
    if scale == 1.0:
        return result
    import dataclasses

    if dataclasses.is_dataclass(result) and not isinstance(result, type):
        updates = {}
        for name in ("dev", "ci_low", "ci_high"):
            if hasattr(result, name) and getattr(result, name) is not None:
                updates[name] = np.asarray(getattr(result, name)) * scale
        return dataclasses.replace(result, **updates)
    raise PerfError(f"cannot rescale an Allan result of type {type(result).__name__}")


def _recommend(rows: list[PerfRow]) -> list[Recommendation]:
    recs: list[Recommendation] = []
    grid = [r for r in rows if r.group == "adev_tau_grid"]
    if grid:
        n_max = max(r.n_samples for r in grid)
        at = [r for r in grid if r.n_samples == n_max]
        best = min(r.error for r in at)
        # Equal within the statistics: the fit error differs from seed to seed by far more than
        # 10 % of itself, so a grid within 10 % (or 0.01 absolute) of the best is as good.
        good = [r for r in at if r.error <= best * 1.10 + 0.01]
        pick = min(good, key=lambda r: r.time_s)
        fastest = min(at, key=lambda r: r.time_s)
        recs.append(Recommendation(
            "Allan tau grid", pick.setting,
            f"at {n_max:.0e} samples its N/B/K fit error is {pick.error:.3g} against the best "
            f"{best:.3g}, in {pick.time_s:.3g} s (fastest grid {fastest.setting}: "
            f"{fastest.time_s:.3g} s, error {fastest.error:.3g})"))
    acc = [r for r in rows if r.group == "adev_accumulation"]
    if acc:
        # Judge each accumulation by its worst error over the hard cases and its total time.
        kinds = {"int64": "exact integer counts", "float64": "float64", "float32": "float32"}
        worst = {k: max((r.error for r in acc if r.setting.startswith(k)), default=math.nan)
                 for k in kinds}
        cost = {k: sum(r.time_s for r in acc if r.setting.startswith(k)) for k in kinds}
        if all(math.isfinite(worst[k]) for k in ("int64", "float64")):
            # Integer counts are exact whatever the offset: they win unless they cost far more
            # (5x) than float64.
            ok = worst["int64"] <= worst["float64"] and cost["int64"] <= 5 * cost["float64"]
            reason = "; ".join(f"{kinds[k]}: worst error {worst[k]:.2g}, {cost[k]:.3g} s"
                               for k in kinds if math.isfinite(worst[k]))
            recs.append(Recommendation(
                "Allan accumulation", kinds["int64"] if ok else kinds["float64"],
                f"{reason} (over {len({r.extra.get('case') for r in acc})} hard cases, "
                f"{acc[0].n_samples:.0e} samples)"))
    ov = [r for r in rows if r.group == "adev_overlap"]
    if len(ov) == 2:
        pick = min(ov, key=lambda r: r.error)
        other = next(r for r in ov if r is not pick)
        recs.append(Recommendation(
            "Allan estimator", pick.setting,
            f"rms error vs analytic white noise {pick.error:.3g} against {other.error:.3g} "
            f"({pick.time_s:.3g} s against {other.time_s:.3g} s)"))
    welch = [r for r in rows if r.group == "welch_rnd"]
    if welch:
        pick = min(welch, key=lambda r: r.error)
        recs.append(Recommendation(
            "Welch segment length", pick.setting,
            f"lowest rms RND error {pick.error:.3g} (bias {pick.extra.get('bias', 0):.2g}, "
            f"spread {pick.extra.get('spread', 0):.2g}) in {pick.time_s:.3g} s"))
    bud = [r for r in rows if r.group == "budget_vibration"]
    if bud:
        # Every setting costs microseconds, so pick for accuracy: the cheapest one that is exact
        # to 1e-9 (far below the 1 % the case study asks for), and the best general method.
        exact_rows = [r for r in bud if r.error <= 1e-9] or bud
        pick = min(exact_rows, key=lambda r: r.time_s)
        adaptive = [r for r in bud if "adaptive" in r.name]
        general = min(adaptive, key=lambda r: (r.error > 1e-9, r.time_s)) if adaptive else None
        reason = (f"exact to {pick.error:.2g} in {pick.time_s * 1e6:.3g} us; all settings take "
                  f"{min(r.time_s for r in bud) * 1e6:.3g}-{max(r.time_s for r in bud) * 1e6:.3g}"
                  " us, so accuracy decides")
        if general is not None and general is not pick:
            reason += (f"; for breakpoint tables (no closed form) {general.setting} "
                       f"(error {general.error:.2g}, {general.time_s * 1e6:.3g} us)")
        recs.append(Recommendation("vibration integral", pick.setting, reason))
    return recs


def run_suite(
    *,
    quick: bool = True,
    seed: int = 20261214,
    max_samples: int | None = None,
    runs: int | None = None,
    groups: Sequence[str] | None = None,
    on_stage: Callable[[str], None] | None = None,
) -> PerfReport:
    """Run the speed-against-error suite and return its report.

    Parameters
    ----------
    quick:
        The quick preset (under a minute on a 2-core machine) instead of the full one.
    seed:
        Seed of every synthetic record (the suite is deterministic but for timings).
    max_samples:
        Cap every record length (used by the tests to stay fast).
    runs:
        Timed repetitions per setting (the median is reported); default 3 quick, 5 full.
    groups:
        Only these groups (default: all).
    on_stage:
        Called with a one-line description before each measurement (progress messages).
    """
    cfg = SuiteConfig.preset(quick=quick, max_samples=max_samples, runs=runs)
    suite = _Suite(cfg, seed=seed, on_stage=on_stage)
    steps: dict[str, Callable[[], None]] = {
        "adev_tau_grid": suite.tau_grids,
        "adev_accumulation": suite.accumulation,
        "adev_overlap": suite.overlap,
        "adev_axes": suite.axes,
        "noise_terms": suite.noise_terms,
        "welch_rnd": suite.welch,
        "budget_vibration": suite.budget,
        "peer_allantools": suite.allantools,
    }
    chosen = list(groups) if groups else list(steps)
    unknown = [g for g in chosen if g not in steps]
    if unknown:
        raise PerfError(f"unknown group(s) {unknown}; allowed: {list(steps)}")
    t0 = time.perf_counter()
    for g in chosen:
        steps[g]()
        suite.drop_data()  # records of 1e7 samples are 80 MB each: keep one group's at a time
    env = {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "cpus": _cpu_count(),
        "allan_kernel": importlib.import_module("bench.analysis.allan").kernel(),
    }
    truth = {"arw_dps_rts": TRUE_N_DPS_RTS, "bias_instability_dps": TRUE_B_DPS,
             "rrw_dps_per_rts": TRUE_K_DPS_RTS, "rate_hz": SYNTH_RATE_HZ,
             "lsb_dps": GYRO_LSB_DPS}
    return PerfReport(rows=suite.rows, recommendations=_recommend(suite.rows), quick=quick,
                      seed=seed, elapsed_s=time.perf_counter() - t0, environment=env,
                      left_out=suite.left_out, truth=truth)


def _cpu_count() -> int:
    import os

    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def pareto_front(rows: Sequence[PerfRow]) -> list[PerfRow]:
    """The rows no other row beats in both time and error, by increasing time."""
    front: list[PerfRow] = []
    for r in sorted(rows, key=lambda r: (r.time_s, r.error)):
        if not front or r.error < front[-1].error:
            front.append(r)
    return front


def pareto_figure(report: PerfReport) -> Any:
    """The Pareto plot of the report: time against error, log–log, one colour per group.

    Points are the settings, the dashed line of each group its Pareto front. Rows with an
    error of exactly 0 (the closed-form reference itself) cannot sit on a log axis and are left
    out of the plot (they stay in the table).
    """
    from bench.report import COLOURS, Figure, Series

    fig = Figure(title="speed against error: each point a setting, dashed: Pareto front per group",
                 x_label="compute time (median)", x_unit="s", y_label="relative error",
                 y_unit="1", width_px=1200, height_px=760, legend_offset=(230, -40))
    groups: dict[str, list[PerfRow]] = {}
    for r in report.rows:
        if r.error > 0.0:
            groups.setdefault(r.group, []).append(r)
    for i, (name, rows) in enumerate(groups.items()):
        colour = COLOURS[i % len(COLOURS)]
        fig.series.append(Series(name, [r.time_s for r in rows], [r.error for r in rows],
                                 style="points", colour=colour))
        front = pareto_front(rows)
        if len(front) > 1:
            fig.series.append(Series("", [r.time_s for r in front],
                                     [r.error for r in front], style="dash", colour=colour,
                                     width=1.2))
    return fig
