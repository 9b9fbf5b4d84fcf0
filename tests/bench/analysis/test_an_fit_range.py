"""The noise-term fit range of ``analyze_channels`` (``bench analyze``) and the flat band it
starts from, on the simulated ADIS16488A: 120 s of the shipped static-bench scene at 2460 SPS
(the noise model: white rate noise through the 404 and 757 Hz poles, flicker, the datasheet
terms).

Tolerances: at 120 s the fitted ARW has a standard error of ~0.8 % and the RND's interval is
~1 % wide; with the fit's own model bias (~0.7 %) 4 % is well over 3 sigma. The effect guarded
against is -30 %.
"""

from __future__ import annotations

import numpy as np
import pytest

from bench.analysis import analyze_channels, psd
from bench.errors import AnalysisError
from bench.scene import load_scene, shipped_scenes
from bench.synth import NoiseModel
from drivers.sim.source import CHANNELS

pytestmark = pytest.mark.kernels("default")

RATE = 2460.0


@pytest.fixture(scope="module")
def static_gyro() -> np.ndarray:
    model = NoiseModel(load_scene(shipped_scenes()["static_bench"]), seed=1)
    assert model.fs_hz == RATE
    return model.generate(int(120 * RATE))[:, CHANNELS.index("gyro_x")]


def test_flat_band_stops_below_the_roll_off_on_a_short_record(static_gyro: np.ndarray) -> None:
    """The 154-307 Hz octave is ~1.1 dB down (|H|^2 of the two poles); its well-measured bins
    must end the band even though the lowest octaves of a 120 s record are loose (8 bins)."""
    p = psd.welch_psd(static_gyro, RATE)
    r = psd.rate_noise_density(p)
    assert r.auto_band
    assert r.band_hz[1] == pytest.approx(153.75, rel=1e-3)


def test_auto_fit_range_starts_past_the_roll_off_and_the_arw_agrees_with_the_psd(
        static_gyro: np.ndarray) -> None:
    doc = analyze_channels(static_gyro, RATE)["channels"]["gyro_x"]
    nt = doc["noise_terms"]
    assert nt["fit_tau_min_s"] == pytest.approx(2.0 / 153.75, rel=1e-3)
    assert nt["fit_tau_min_rule"].startswith("auto: 2 / 153.8 Hz")
    assert nt["tau_range_s"][0] >= nt["fit_tau_min_s"]
    assert doc["adev"]["tau_s"][0] == pytest.approx(1.0 / RATE)  # the table keeps every tau
    assert doc["arw_deg_rthr"] / doc["arw_psd_deg_rthr"] == pytest.approx(1.0, abs=0.04)


def test_fitting_every_tau_reads_the_arw_low(static_gyro: np.ndarray) -> None:
    doc = analyze_channels(static_gyro, RATE, fit_tau_min_s=None)["channels"]["gyro_x"]
    assert doc["noise_terms"]["fit_tau_min_rule"] == "every tau"
    assert doc["arw_deg_rthr"] / doc["arw_psd_deg_rthr"] < 0.8  # measured 0.69


def test_given_fit_range_is_used_and_checked(static_gyro: np.ndarray) -> None:
    doc = analyze_channels(static_gyro[:50_000], RATE, fit_tau_min_s=0.1)["channels"]["gyro_x"]
    assert doc["noise_terms"]["fit_tau_min_rule"] == "given"
    assert doc["noise_terms"]["tau_range_s"][0] >= 0.1
    with pytest.raises(AnalysisError, match="beyond the longest tau"):
        analyze_channels(static_gyro[:50_000], RATE, fit_tau_min_s=1e4)
    with pytest.raises(AnalysisError, match="give seconds, None or 'auto'"):
        analyze_channels(static_gyro[:50_000], RATE, fit_tau_min_s="late")


def test_auto_fit_range_falls_back_to_every_tau_on_white_noise() -> None:
    """A PSD flat up to Nyquist has no roll-off to step past."""
    y = np.random.default_rng(3).standard_normal(100_000)
    nt = analyze_channels(y, RATE)["channels"]["gyro_x"]["noise_terms"]
    assert nt["fit_tau_min_s"] is None and "flat up to Nyquist" in nt["fit_tau_min_rule"]
    assert nt["tau_range_s"][0] == pytest.approx(1.0 / RATE)
