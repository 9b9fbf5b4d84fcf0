"""``bench analyze``: rms, rate noise density, IEEE Std 952 terms and Allan deviation per gyro.

SOURCE is a recording (``.adrec``, analysed from its exact integer counts and scale factor) or
a ``.npy`` / ``.csv`` file of samples with ``--rate`` and ``--units``. With ``--scene`` the
measurement is compared with the scene's predicted noise budget.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from bench.errors import BenchError, UsageError

NAME = "analyze"
HELP = "rms, rate noise density, ARW/bias instability/RRW and Allan deviation of gyro samples"
EXAMPLES = [
    "bench analyze capture.adrec",
    "bench analyze static.npy --rate 2460 --units counts32 --json",
    "bench analyze log.csv --rate 2460 --units dps --channel gyro_x --taus decade",
    "bench analyze capture.adrec --scene fixtures/scenes/case_study.toml --reference static.adrec",
]

UNIT_CHOICES = ("dps", "rad_s", "counts16", "counts32")


class SourceNotFoundError(BenchError, FileNotFoundError):
    """The SOURCE (or --reference) file does not exist: a runtime failure, exit status 1."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", metavar="SOURCE",
                        help="recording (.adrec) or samples (.npy, .csv with columns gyro_x, "
                             "gyro_y, gyro_z; a 1-D .npy is gyro_x)")
    parser.add_argument("--json", action="store_true", help="print JSON only (DESIGN shape)")
    parser.add_argument("--rate", type=float, metavar="HZ",
                        help="sample rate of a .npy/.csv source, Hz (required for those)")
    parser.add_argument("--units", choices=UNIT_CHOICES, default=None,
                        help="unit of a .npy/.csv source (default dps); counts16 = 0.02 °/s/LSB, "
                             "counts32 = 0.02/65536 °/s/LSB")
    parser.add_argument("--channel", action="append", metavar="NAME",
                        help="analyse only this channel (repeatable; default all gyro channels)")
    parser.add_argument("--taus", default="octave",
                        help="tau grid: octave, decade, all (Theta(N^2)), or comma-separated "
                             "taus in seconds (default octave)")
    parser.add_argument("--nperseg", type=int, default=None,
                        help="Welch segment length (default: a power of two, >= 16 averages)")
    parser.add_argument("--band", type=float, nargs=2, metavar=("LO_HZ", "HI_HZ"),
                        help="band for the rate noise density (default: found automatically)")
    parser.add_argument("--fit-tau-min", default="auto", metavar="SECONDS|auto",
                        help="shortest tau of the noise-term fit: seconds, 0 for every tau, or "
                             "auto (default: 2 periods of the upper edge of the flat PSD band, "
                             "past the sensor's roll-off)")
    parser.add_argument("--ci-level", type=float, default=0.683,
                        help="confidence level of the intervals (default 0.683)")
    parser.add_argument("--scene", metavar="SCENE",
                        help="compare with the noise budget predicted for this scene file")
    parser.add_argument("--reference", metavar="STATIC",
                        help="static reference for the comparison: a recording or samples "
                             "(analysed like SOURCE) or a 'bench analyze --json' file")


def _parse_fit_tau_min(text: str) -> float | str:
    if text == "auto":
        return text
    try:
        value = float(text)
    except ValueError as exc:
        raise UsageError(f"--fit-tau-min {text!r}: give seconds (>= 0) or auto") from exc
    if not math.isfinite(value) or value < 0:
        raise UsageError(f"--fit-tau-min {text!r}: give seconds (>= 0) or auto")
    return value


def _parse_taus(text: str) -> Any:
    if text in ("octave", "decade", "all"):
        return text
    try:
        values = [float(t) for t in text.split(",") if t.strip()]
    except ValueError as exc:
        raise UsageError(
            f"--taus {text!r}: give octave, decade, all, or comma-separated taus in seconds"
        ) from exc
    if not values:
        raise UsageError("--taus: the list of taus is empty")
    return values


def _load_samples(path: Path, *, rate: float | None, units: str | None,
                 channels: list[str] | None) -> tuple[dict[str, Any], float, dict[str, Any]]:
    """Samples of a SOURCE as ({channel: array}, rate_hz, unit options for analyze_channels)."""
    import numpy as np

    from bench.analysis.channels import GYRO_CHANNELS

    if not path.exists():
        raise SourceNotFoundError(f"SOURCE {path} does not exist")
    recording_mod = _recording_module()
    if recording_mod is not None and recording_mod.is_recording(path):
        if rate is not None or units is not None:
            raise UsageError("--rate and --units come from the recording's header; leave them out")
        rec = recording_mod.open_recording(path)
        have = [c for c in rec.channels if c.startswith("gyro_")]
        wanted = channels or have
        missing = [c for c in wanted if c not in have]
        if missing:
            raise UsageError(f"channel(s) {', '.join(missing)} not in {path}; it has "
                             f"{', '.join(have) or 'no gyro channel'}")
        data = {c: rec.channel_counts(c) for c in wanted}
        scales = {rec.scale(c)[0] for c in wanted}
        if len(scales) != 1:
            raise UsageError(f"channels of {path} have different scales {sorted(scales)}; "
                             "analyse them one at a time with --channel")
        return data, float(rec.rate_hz), {"unit": "counts", "scale": scales.pop()}
    if rate is None:
        raise UsageError(f"--rate HZ is required for {path.suffix or 'this'} sources")
    unit = units or "dps"
    suffix = path.suffix.lower()
    if suffix == ".npy":
        arr = np.load(path, mmap_mode="r")
        if arr.ndim == 1:
            data = {GYRO_CHANNELS[0]: arr}
        elif arr.ndim == 2 and arr.shape[1] <= 3:
            data = {GYRO_CHANNELS[c]: arr[:, c] for c in range(arr.shape[1])}
        else:
            raise UsageError(f"{path}: array of shape {arr.shape}; give (n,) or (n, <=3)")
    elif suffix == ".csv":
        data = _load_csv(path)
    else:
        raise UsageError(f"SOURCE {path}: unknown kind; give a recording (.adrec), .npy or .csv")
    if unit.startswith("counts"):
        for name, v in list(data.items()):
            if v.dtype.kind == "f":
                if not np.all(np.isfinite(v)) or not np.all(v == np.rint(v)):
                    raise UsageError(f"{path}: --units {unit} needs integer counts in {name}")
                data[name] = v.astype(np.int64)
    if channels:
        missing = [c for c in channels if c not in data]
        if missing:
            raise UsageError(f"channel(s) {', '.join(missing)} not in {path}; it has "
                             f"{', '.join(data)}")
        data = {c: data[c] for c in channels}
    return data, float(rate), {"unit": unit}


def _load_csv(path: Path) -> dict[str, Any]:
    import numpy as np

    from bench.analysis.channels import GYRO_CHANNELS

    with open(path, encoding="utf-8") as f:
        first = f.readline()
    cells = [c.strip() for c in first.strip().split(",")]
    has_header = any(c and not _is_number(c) for c in cells)
    try:
        table = np.loadtxt(path, delimiter=",", skiprows=1 if has_header else 0, ndmin=2,
                           dtype=np.float64)
    except ValueError as exc:
        raise UsageError(f"{path}: not a numeric CSV ({exc})") from exc
    if has_header:
        cols = {name: i for i, name in enumerate(cells)}
        gyro = [c for c in GYRO_CHANNELS if c in cols]
        if not gyro:
            raise UsageError(f"{path}: no gyro_x/gyro_y/gyro_z column; columns are "
                             f"{', '.join(cells)}")
        return {c: np.ascontiguousarray(table[:, cols[c]]) for c in gyro}
    if table.shape[1] > 3:
        raise UsageError(f"{path}: {table.shape[1]} unnamed columns; at most 3 (gyro_x, gyro_y, "
                         "gyro_z) or add a header row")
    return {GYRO_CHANNELS[c]: np.ascontiguousarray(table[:, c]) for c in range(table.shape[1])}


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _recording_module() -> Any:
    try:
        import bench.recording as recording
    except ImportError:
        return None
    return recording


def analyze_source(path: Path, args: argparse.Namespace) -> dict[str, Any]:
    """Analyse one SOURCE with the command's options; returns the ``--json`` dict."""
    from bench.analysis import analyze_channels

    data, rate, unit_opts = _load_samples(path, rate=args.rate, units=args.units,
                                         channels=args.channel)
    result = analyze_channels(data, rate, taus=_parse_taus(args.taus), nperseg=args.nperseg,
                              band_hz=tuple(args.band) if args.band else None,
                              ci_level=args.ci_level,
                              fit_tau_min_s=_parse_fit_tau_min(args.fit_tau_min), **unit_opts)
    return {"source": str(path), **result}


def _reference(path: Path, args: argparse.Namespace) -> dict[str, Any]:
    if path.suffix.lower() == ".json":
        try:
            return dict(json.loads(path.read_text(encoding="utf-8")))
        except (OSError, ValueError) as exc:
            raise UsageError(f"--reference {path}: not a readable JSON file ({exc})") from exc
    return analyze_source(path, args)


def _comparison(measured: dict[str, Any], args: argparse.Namespace) -> Any:
    try:
        from bench.budget import predict
        from bench.budget.compare import compare
        from bench.scene import load_scene
    except ImportError as exc:
        raise UsageError(f"--scene needs the noise budget (bench.budget.compare): {exc}") from exc
    reference = _reference(Path(args.reference), args) if args.reference else None
    budget = predict(load_scene(args.scene))
    return compare(measured, budget, reference=reference)


def run(args: argparse.Namespace) -> int:
    if args.reference and not args.scene:
        raise UsageError("--reference is used with --scene (the comparison)")
    result = analyze_source(Path(args.source), args)
    comparison = _comparison(result, args) if args.scene else None
    if comparison is not None:
        result["comparison"] = comparison.to_json()
    if args.json:
        sys.stdout.write(json.dumps(result, allow_nan=False) + "\n")
        return 0
    sys.stdout.write(format_text(result))
    if comparison is not None:
        sys.stdout.write("\n" + comparison.format_table().rstrip("\n") + "\n")
    return 0


def _fmt(value: Any, spec: str = ".4g") -> str:
    if value is None:
        return "not identifiable"
    if isinstance(value, float) and not math.isfinite(value):
        return "inf"
    return format(value, spec)


def format_text(result: dict[str, Any]) -> str:
    """The terminal report: one block per channel, then its Allan deviation table."""
    lines = [f"source {result['source']}: {result['n_samples']} samples at "
             f"{result['rate_hz']:g} SPS ({result['n_samples'] / result['rate_hz']:.4g} s), "
             f"units {result['unit_in']}"]
    for name, ch in result["channels"].items():
        psd = ch.get("psd", {})
        nt = ch["noise_terms"]
        lines.append("")
        lines.append(f"{name}")
        lines.append(f"  rms                  {_fmt(ch['rms_dps'])} °/s   (mean "
                     f"{_fmt(ch['mean_dps'])} °/s)")
        if ch["rnd_dps_rthz"] is None:
            lines.append(f"  rate noise density   not available: {psd.get('error', '')}")
        else:
            ci = psd["rnd_ci_dps_rthz"]
            band = psd["rnd_band_hz"]
            lines.append(
                f"  rate noise density   {_fmt(ch['rnd_dps_rthz'])} °/s/√Hz "
                f"[{_fmt(ci[0])}, {_fmt(ci[1])}] over {band[0]:.3g}–{band[1]:.4g} Hz "
                f"({psd['n_averages']} averages of {psd['nperseg']})")
        if nt["no_noise"]:
            lines.append(f"  noise terms          {nt['message']}")
        else:
            lo, hi = nt["tau_range_s"]
            rule = nt.get("fit_tau_min_rule", "every tau")
            lines.append(f"  noise-term fit       tau {lo:.3g}–{hi:.3g} s, {nt['n_points']} "
                         f"points: {rule}")
            for key, label, unit in (("N_deg_rthr", "angle random walk", "°/√h"),
                                     ("B_deg_hr", "bias instability", "°/h"),
                                     ("K_deg_hr_rthr", "rate random walk", "°/h/√h")):
                term = nt[key]
                if term["identifiable"]:
                    lines.append(f"  {label:<20} {_fmt(term['value'])} ± "
                                 f"{_fmt(term['sigma'], '.2g')} {unit}")
                else:
                    lines.append(f"  {label:<20} {term['reason']}")
            cross = nt["psd_cross_check"]
            if cross["N_from_psd_deg_rthr"] is not None:
                lines.append(f"  ARW from PSD         {_fmt(cross['N_from_psd_deg_rthr'])} °/√h "
                             "(RND/√2)")
        ad = ch["adev"]
        lines.append(f"  Allan deviation ({ad['statistic']}), {ad['ci_level']:.1%} intervals:")
        lines.append("      tau_s        dev_dps        ci_low       ci_high        n      edf")
        for i, tau in enumerate(ad["tau_s"]):
            hi = ad["ci_high_dps"][i]
            lines.append(f"  {tau:9.4g}  {ad['dev_dps'][i]:13.5g}  {ad['ci_low_dps'][i]:12.5g}  "
                         f"{_fmt(hi, '12.5g') if hi is not None else 'inf':>12}  "
                         f"{ad['n'][i]:7d}  {ad['edf'][i]:7.4g}")
        if ad["dropped_tau_s"]:
            lines.append(f"  dropped taus beyond the stop ratio: {ad['dropped_tau_s']}")
    return "\n".join(lines) + "\n"
