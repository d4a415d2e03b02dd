"""exo.signal against scipy.signal, call for call, plus bad-argument errors.

Oracle: SciPy (butter(..., output='sos'), sosfilt, sosfilt_zi, sosfiltfilt, welch) and numpy
(np.interp, np.linspace, a trapezoidal median frequency computed on SciPy's Welch PSD).
"""

import re

import numpy as np
import pytest

scipy_signal = pytest.importorskip("scipy.signal")

from exo import signal as es  # noqa: E402

TOL = 1e-9

# (btype, Wn in Hz at fs = 1000) grid; scaled with fs below.
DESIGNS = [
    ("low", 1.0),  # the paper's envelope low-pass
    ("low", 5.0),
    ("low", 100.0),
    ("low", 250.0),
    ("low", 450.0),
    ("high", 0.5),
    ("high", 20.0),
    ("high", 300.0),
    ("bandpass", (20.0, 450.0)),  # the paper's EMG band-pass
    ("bandpass", (20.0, 500.0 * 0.98)),
    ("bandpass", (1.0, 10.0)),
    ("bandpass", (100.0, 150.0)),
    ("bandstop", (45.0, 55.0)),
    ("bandstop", (10.0, 400.0)),
]


def _rng(seed=0):
    return np.random.default_rng(seed)


@pytest.mark.parametrize("fs", [1000.0, 2000.0, 250.0])
@pytest.mark.parametrize("order", range(1, 9))
@pytest.mark.parametrize("btype,wn", DESIGNS)
def test_butter_matches_scipy(btype, wn, order, fs):
    w = np.asarray(wn, dtype=float) * fs / 1000.0
    ref = scipy_signal.butter(order, w, btype=btype, fs=fs, output="sos")
    got = es.butter(order, w, btype=btype, fs=fs)
    assert got.shape == ref.shape
    np.testing.assert_allclose(got, ref, rtol=0, atol=TOL)


@pytest.mark.parametrize("order", [1, 2, 5, 8])
@pytest.mark.parametrize("btype,wn", [("low", 0.3), ("high", 0.05), ("band", [0.1, 0.6]), ("stop", [0.2, 0.4])])
def test_butter_normalized_frequencies_and_btype_aliases(btype, wn, order):
    ref = scipy_signal.butter(order, wn, btype=btype, output="sos")
    np.testing.assert_allclose(es.butter(order, wn, btype), ref, rtol=0, atol=TOL)


def test_paper_filters():
    sos_bp = es.butter(4, [20.0, 450.0], btype="bandpass", fs=1000.0)
    sos_lp = es.butter(2, 1.0, fs=1000.0)
    np.testing.assert_allclose(
        sos_bp, scipy_signal.butter(4, [20, 450], "bandpass", fs=1000, output="sos"), rtol=0, atol=TOL
    )
    np.testing.assert_allclose(sos_lp, scipy_signal.butter(2, 1, fs=1000, output="sos"), rtol=0, atol=TOL)
    # The whole Fig. 5 chain on synthetic EMG: band-pass, rectify, zero-phase 1 Hz envelope.
    x = _rng(5).standard_normal(20000) * (1.0 + np.sin(np.linspace(0, 6, 20000)) ** 2)
    ref = scipy_signal.sosfiltfilt(
        scipy_signal.butter(2, 1, fs=1000, output="sos"),
        np.abs(scipy_signal.sosfilt(scipy_signal.butter(4, [20, 450], "bandpass", fs=1000, output="sos"), x)),
    )
    got = es.envelope(es.sosfilt(sos_bp, x), 1000.0)
    np.testing.assert_allclose(got, ref, rtol=0, atol=TOL)


@pytest.mark.parametrize("btype,wn,order", [("bandpass", (200.0, 300.0), 10), ("bandstop", (200.0, 300.0), 6)])
def test_band_symmetric_about_quarter_fs_gives_the_same_filter(btype, wn, order):
    # Poles tie exactly in distance to the unit circle here; SciPy's section order is decided by
    # rounding, ours may differ (documented), but the cascade is the same filter.
    ref = scipy_signal.butter(order, wn, btype=btype, fs=1000.0, output="sos")
    got = es.butter(order, wn, btype=btype, fs=1000.0)
    x = _rng(1).standard_normal(3000)
    np.testing.assert_allclose(es.sosfilt(got, x), scipy_signal.sosfilt(ref, x), rtol=0, atol=TOL)
    np.testing.assert_allclose(es.sosfiltfilt(got, x), scipy_signal.sosfiltfilt(ref, x), rtol=0, atol=TOL)


FILTERS = [
    (2, 1.0, "low"),
    (3, 40.0, "low"),
    (8, 100.0, "low"),
    (5, 20.0, "high"),
    (4, (20.0, 450.0), "bandpass"),
    (3, (30.0, 60.0), "bandpass"),
    (2, (45.0, 55.0), "bandstop"),
    (7, 300.0, "high"),
]


@pytest.mark.parametrize("order,wn,btype", FILTERS)
@pytest.mark.parametrize("n", [200, 5000])
def test_sosfilt_and_sosfiltfilt_match_scipy(order, wn, btype, n):
    sos = scipy_signal.butter(order, wn, btype=btype, fs=1000.0, output="sos")
    x = _rng(order * 7 + n).standard_normal(n) * 3.0 + 1.5
    # SciPy's SOS into exo, exo's SOS into SciPy.
    np.testing.assert_allclose(es.sosfilt(sos, x), scipy_signal.sosfilt(sos, x), rtol=0, atol=TOL)
    np.testing.assert_allclose(es.sosfiltfilt(sos, x), scipy_signal.sosfiltfilt(sos, x), rtol=0, atol=TOL)
    mine = es.butter(order, wn, btype=btype, fs=1000.0)
    np.testing.assert_allclose(scipy_signal.sosfiltfilt(mine, x), es.sosfiltfilt(sos, x), rtol=0, atol=TOL)
    np.testing.assert_allclose(es.sosfilt_zi(sos), scipy_signal.sosfilt_zi(sos), rtol=0, atol=TOL)


def test_sosfiltfilt_at_the_minimum_length():
    # padlen = 3 * (2 * n_sections + 1 - min(#b2 == 0, #a2 == 0)): 3 * (2*2 + 1 - 1) = 12 for N = 3.
    sos = scipy_signal.butter(3, 0.2, output="sos")
    x = _rng(2).standard_normal(13)
    np.testing.assert_allclose(es.sosfiltfilt(sos, x), scipy_signal.sosfiltfilt(sos, x), rtol=0, atol=TOL)
    with pytest.raises(ValueError, match=r"x has 12 samples; sosfiltfilt needs more than padlen = 12 samples"):
        es.sosfiltfilt(sos, x[:12])
    with pytest.raises(ValueError):
        scipy_signal.sosfiltfilt(sos, x[:12])


def test_sosfilt_with_zi_and_online_filter():
    sos = scipy_signal.butter(4, [20.0, 450.0], "bandpass", fs=1000.0, output="sos")
    x = _rng(3).standard_normal(1000)
    zi = scipy_signal.sosfilt_zi(sos) * x[0]
    y_ref, zf_ref = scipy_signal.sosfilt(sos, x, zi=zi)
    y, zf = es.sosfilt(sos, x, zi=zi)
    np.testing.assert_allclose(y, y_ref, rtol=0, atol=TOL)
    np.testing.assert_allclose(zf, zf_ref, rtol=0, atol=TOL)
    f = es.SosFilter(sos)
    online = np.array([f.step(v) for v in x])
    np.testing.assert_allclose(online, scipy_signal.sosfilt(sos, x), rtol=0, atol=TOL)
    f.reset()
    f.settle(2.0)
    np.testing.assert_allclose(f.state, scipy_signal.sosfilt_zi(sos) * 2.0, rtol=0, atol=TOL)
    with pytest.raises(ValueError, match=r"^x = nan is not finite$|^x = NaN is not finite$"):
        f.step(float("nan"))


@pytest.mark.parametrize(
    "n,nperseg,noverlap",
    [(10000, None, None), (10000, 256, 128), (10000, 500, 250), (10000, 1000, 500), (4000, 1000, 0),
     (3001, 333, 100), (5000, 255, 254), (100, None, None), (777, 777, None)],
)
@pytest.mark.parametrize("fs", [1000.0, 1.0])
def test_welch_matches_scipy(n, nperseg, noverlap, fs):
    x = _rng(n).standard_normal(n) + 0.3 * np.sin(2 * np.pi * 0.07 * np.arange(n)) + 2.0
    f_ref, p_ref = scipy_signal.welch(x, fs=fs, nperseg=nperseg, noverlap=noverlap)
    f, p = es.welch(x, fs=fs, nperseg=nperseg, noverlap=noverlap)
    np.testing.assert_allclose(f, f_ref, rtol=1e-12, atol=0)
    np.testing.assert_allclose(p, p_ref, rtol=TOL, atol=TOL * p_ref.max())


def _median_frequency_numpy(f, p, band=None):
    """The documented definition, in numpy: trapezoidal cumulative, first crossing of one half."""
    if band is not None:
        keep = (f >= band[0]) & (f <= band[1])
        f, p = f[keep], p[keep]
    cum = np.concatenate(([0.0], np.cumsum((p[1:] + p[:-1]) / 2 * np.diff(f))))
    half = cum[-1] / 2
    j = np.argmax(cum[1:] >= half)
    return f[j] + (half - cum[j]) / (cum[j + 1] - cum[j]) * (f[j + 1] - f[j])


@pytest.mark.parametrize("band", [None, (20.0, 450.0), (20.0, 500.0), (33.3, 77.7)])
@pytest.mark.parametrize("nperseg", [256, 500, 1000])
def test_median_frequency_matches_numpy_on_scipy_welch(band, nperseg):
    sos = scipy_signal.butter(2, [20.0, 450.0], "bandpass", fs=1000.0, output="sos")
    x = scipy_signal.sosfilt(sos, _rng(nperseg).standard_normal(8000))
    f, p = scipy_signal.welch(x, fs=1000.0, nperseg=nperseg)
    got = es.median_frequency(f, p, band)
    assert got == pytest.approx(_median_frequency_numpy(f, p, band), rel=1e-12)
    # On its own Welch PSD as well.
    f2, p2 = es.welch(x, fs=1000.0, nperseg=nperseg)
    assert es.median_frequency(f2, p2, band) == pytest.approx(got, rel=1e-9)


def test_median_frequency_splits_the_power():
    f = np.linspace(0.0, 500.0, 501)
    p = np.exp(-(((f - 120.0) / 40.0) ** 2))
    m = es.median_frequency(f, p)
    below = np.trapezoid(p[f <= m], f[f <= m]) if hasattr(np, "trapezoid") else np.trapz(p[f <= m], f[f <= m])
    total = np.trapezoid(p, f) if hasattr(np, "trapezoid") else np.trapz(p, f)
    assert abs(below / total - 0.5) < 0.01  # within one bin of the exact split
    assert m == pytest.approx(120.0, abs=1.0)  # symmetric bump: median at its centre


def test_rectify_envelope_normalize():
    x = _rng(4).standard_normal(3000)
    np.testing.assert_array_equal(es.rectify(x), np.abs(x))
    lp = scipy_signal.butter(2, 1.0, fs=1000.0, output="sos")
    np.testing.assert_allclose(es.envelope(x, 1000.0), scipy_signal.sosfiltfilt(lp, np.abs(x)), rtol=0, atol=TOL)
    np.testing.assert_allclose(
        es.envelope(x, 1000.0, 5.0, 4, zero_phase=False),
        scipy_signal.sosfilt(scipy_signal.butter(4, 5.0, fs=1000.0, output="sos"), np.abs(x)),
        rtol=0,
        atol=TOL,
    )
    v = np.array([-0.1, 0.05, 0.2, 0.35, 0.6])
    np.testing.assert_allclose(es.normalize_mvc(v, 0.35, rest=0.05, clip=False), (v - 0.05) / 0.3, rtol=1e-15)
    np.testing.assert_allclose(es.normalize_mvc(v, 0.35, rest=0.05), np.clip((v - 0.05) / 0.3, 0, 1), rtol=1e-15)
    np.testing.assert_allclose(es.normalize_mvc(v, 0.5), np.clip(v / 0.5, 0, 1), rtol=1e-15)
    # Power subtraction, against NumPy: 0 below rest clipped, linear below it unclipped.
    full = 0.35**2 - 0.05**2
    power = np.where(v >= 0.05, np.sqrt(np.clip(v**2 - 0.05**2, 0, None) / full), (v - 0.05) / np.sqrt(full))
    np.testing.assert_allclose(es.normalize_mvc(v, 0.35, rest=0.05, clip=False, subtract="power"), power, rtol=1e-14)
    np.testing.assert_allclose(es.normalize_mvc(v, 0.35, rest=0.05, subtract="power"), np.clip(power, 0, 1), rtol=1e-14)
    # With no baseline both forms are eq 7 itself.
    np.testing.assert_allclose(es.normalize_mvc(v, 0.5, subtract="power"), np.clip(v / 0.5, 0, 1), rtol=1e-15)


def test_resample_to_matches_numpy_interp():
    t_src = np.arange(0, 5000) / 1000.0 + 0.0004
    x = _rng(6).standard_normal(t_src.size)
    t_dst = np.arange(1, 999) / 200.0
    np.testing.assert_allclose(es.resample_to(t_src, x, t_dst), np.interp(t_dst, t_src, x), rtol=0, atol=1e-12)
    # Irregular source timestamps.
    t_irr = np.cumsum(_rng(7).uniform(0.5e-3, 1.5e-3, 3000))
    y = np.sin(t_irr * 40)
    t_dst = np.linspace(t_irr[0], t_irr[-1], 500)
    np.testing.assert_allclose(es.resample_to(t_irr, y, t_dst), np.interp(t_dst, t_irr, y), rtol=0, atol=1e-12)


@pytest.mark.parametrize("n,k", [(1000, 250), (2001, 250), (250, 250), (7, 3), (4, 3), (10, 1), (12345, 999)])
def test_equally_spaced_is_rounded_linspace(n, k):
    idx = np.round(np.linspace(0, n - 1, k)).astype(np.int64)
    got = es.equally_spaced(n, k)
    assert got.dtype == np.int64
    np.testing.assert_array_equal(got, idx)
    x = np.arange(n) * 0.5
    np.testing.assert_array_equal(es.equally_spaced(x, k), x[idx])
    assert np.all(np.diff(got) > 0)


# ---------------------------------------------------------------- bad arguments and messages


@pytest.mark.parametrize(
    "args,kwargs,message",
    [
        ((0, 10.0), {"fs": 100.0}, "filter order N must satisfy 1 <= N <= 500, got 0"),
        ((-2, 10.0), {"fs": 100.0}, "filter order N must satisfy 1 <= N <= 500, got -2"),
        ((2, 50.0), {"fs": 100.0}, "Wn = 50 must satisfy 0 < Wn < fs/2 = 50"),
        ((2, 0.0), {"fs": 100.0}, "Wn = 0 must satisfy 0 < Wn < fs/2 = 50"),
        ((2, 1.0), {}, "Wn = 1 must satisfy 0 < Wn < fs/2 = 1"),
        ((2, float("inf")), {}, "Wn = inf must satisfy 0 < Wn < fs/2 = 1"),
        ((2, [20.0, 600.0], "bandpass"), {"fs": 1000.0}, "Wn[1] = 600 must satisfy 0 < Wn[1] < fs/2 = 500"),
        ((2, [-1.0, 400.0], "bandpass"), {"fs": 1000.0}, "Wn[0] = -1 must satisfy 0 < Wn[0] < fs/2 = 500"),
        ((2, [450.0, 20.0], "bandpass"), {"fs": 1000.0}, "band edges must satisfy Wn[0] < Wn[1], got Wn = [450, 20]"),
        ((2, 10.0, "bandpass"), {"fs": 1000.0}, "Wn must be [low, high] for btype = 'bandpass', got 1 values"),
        ((2, [1.0, 2.0], "low"), {"fs": 1000.0}, "Wn must be a single critical frequency for btype = 'low', got 2 values"),
        ((2, 10.0, "notch"), {"fs": 1000.0}, "btype = 'notch' is invalid"),
        ((2, 10.0), {"fs": -1000.0}, "fs = -1000 is invalid: must be finite and > 0"),
        ((2, [[1.0, 2.0]], "band"), {}, "Wn must be a float or a pair of floats, got an array of shape (1, 2)"),
    ],
)
def test_butter_errors(args, kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        es.butter(*args, **kwargs)


def test_array_argument_errors():
    sos = es.butter(2, 10.0, fs=100.0)
    with pytest.raises(ValueError, match=r"x must be 1-D, got an array of shape \(10, 2\)"):
        es.sosfilt(sos, np.zeros((10, 2)))
    with pytest.raises(ValueError, match=r"x must be 1-D, got an array of shape \(10, 2\)"):
        es.sosfiltfilt(sos, np.zeros((10, 2)))
    with pytest.raises(ValueError, match=r"sos must have shape \(n_sections, 6\), got \(5,\)"):
        es.sosfilt(np.zeros(5), np.zeros(10))
    bad = sos.copy()
    bad[0, 3] = 2.0
    with pytest.raises(ValueError, match=r"sos section 0: a0 = sos\[0\]\[3\] must be 1, got 2"):
        es.sosfilt(bad, np.zeros(10))
    with pytest.raises(ValueError, match=r"x\[3\] = NaN is not finite"):
        es.sosfilt(sos, [0.0, 1.0, 2.0, np.nan])
    with pytest.raises(ValueError, match=r"x\[0\] = inf is not finite"):
        es.rectify([np.inf])
    with pytest.raises(ValueError, match=r"zi must have shape \(n_sections, 2\), got \(3,\)"):
        es.sosfilt(sos, np.zeros(10), zi=np.zeros(3))
    with pytest.raises(ValueError, match=r"zi.len\(\) = 2 is invalid: must equal n_sections = 1"):
        es.sosfilt(sos, np.zeros(10), zi=np.zeros((2, 2)))
    # Integer and list inputs are converted.
    np.testing.assert_allclose(es.sosfilt(sos, [1, 2, 3]), scipy_signal.sosfilt(sos, [1.0, 2.0, 3.0]), atol=TOL)


def test_welch_errors():
    x = _rng(8).standard_normal(100)
    with pytest.raises(ValueError, match="x has 100 samples; welch needs at least nperseg = 256 samples"):
        es.welch(x, fs=1000.0, nperseg=256)
    with pytest.raises(ValueError, match="noverlap = 50 is invalid: must be < nperseg = 50"):
        es.welch(x, nperseg=50, noverlap=50)
    with pytest.raises(ValueError, match="nperseg = 0 is invalid: must be >= 1"):
        es.welch(x, nperseg=0)
    with pytest.raises(ValueError, match="nperseg = -3 is invalid: must be >= 0"):
        es.welch(x, nperseg=-3)
    with pytest.raises(ValueError, match="fs = 0 is invalid: must be finite and > 0"):
        es.welch(x, fs=0.0)
    with pytest.raises(ValueError, match="x is empty"):
        es.welch([])
    with pytest.raises(ValueError, match=r"x must be 1-D, got an array of shape \(2, 50\)"):
        es.welch(x.reshape(2, 50))


def test_median_frequency_errors():
    f = np.arange(5.0)
    p = np.ones(5)
    with pytest.raises(ValueError, match="f has 5 samples but pxx has 4 samples; they must match"):
        es.median_frequency(f, p[:4])
    with pytest.raises(ValueError, match=r"f must be strictly increasing, but f\[2\] = 1 follows f\[1\] = 1"):
        es.median_frequency([0.0, 1.0, 1.0, 2.0, 3.0], p)
    with pytest.raises(ValueError, match="pxx = -1 is invalid: must be non-negative"):
        es.median_frequency(f, [1.0, -1.0, 1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="zero total power in the band"):
        es.median_frequency(f, np.zeros(5))
    with pytest.raises(ValueError, match=r"the band \[1.2, 1.8\] must contain at least 2 frequency bins"):
        es.median_frequency(f, p, (1.2, 1.8))
    with pytest.raises(ValueError, match=r"band\[1\] = 1 is invalid: must be greater than band\[0\]"):
        es.median_frequency(f, p, (3.0, 1.0))


def test_emg_helper_errors():
    with pytest.raises(ValueError, match="mvc = 0.1 must be greater than rest = 0.2"):
        es.normalize_mvc([0.5], 0.1, rest=0.2)
    with pytest.raises(ValueError, match="mvc = inf is not finite"):
        es.normalize_mvc([0.5], np.inf)
    with pytest.raises(ValueError, match=r"subtract must be 'amplitude' or 'power', got \"rms\""):
        es.normalize_mvc([0.5], 1.0, subtract="rms")
    with pytest.raises(ValueError, match="rest = -0.1 must be >= 0 to be subtracted in power"):
        es.normalize_mvc([0.5], 1.0, rest=-0.1, subtract="power")
    with pytest.raises(ValueError, match=r"x\[1\] = NaN is not finite"):
        es.normalize_mvc([0.5, np.nan], 1.0, rest=0.1, subtract="power")
    with pytest.raises(ValueError, match=r"t_src must be strictly increasing, but t_src\[2\] = 0.5 follows t_src\[1\] = 1"):
        es.resample_to([0.0, 1.0, 0.5], [1.0, 2.0, 3.0], [0.2])
    with pytest.raises(ValueError, match=r"t_dst\[1\] = 2 lies outside the source range \[0, 1\]"):
        es.resample_to([0.0, 1.0], [1.0, 2.0], [0.5, 2.0])
    with pytest.raises(ValueError, match=r"t_dst\[0\] = -0.001 lies outside the source range \[0, 1\]"):
        es.resample_to([0.0, 1.0], [1.0, 2.0], [-0.001])
    with pytest.raises(ValueError, match=r"t_dst must be non-decreasing, but t_dst\[1\] = 0.1 follows t_dst\[0\] = 0.5"):
        es.resample_to([0.0, 1.0], [1.0, 2.0], [0.5, 0.1])
    with pytest.raises(ValueError, match="t_src has 2 samples but x has 3 samples; they must match"):
        es.resample_to([0.0, 1.0], [1.0, 2.0, 3.0], [0.5])
    with pytest.raises(ValueError, match=r"k = 300 is invalid: must satisfy 1 <= k <= n = 250"):
        es.equally_spaced(250, 300)
    with pytest.raises(ValueError, match=r"k = 0 is invalid: must satisfy 1 <= k <= n = 10"):
        es.equally_spaced(np.zeros(10), 0)
    with pytest.raises(ValueError, match=r"x must be 1-D, got an array of shape \(2, 5\)"):
        es.equally_spaced(np.zeros((2, 5)), 2)
    with pytest.raises(ValueError, match=r"Wn = 600 must satisfy 0 < Wn < fs/2 = 500"):
        es.envelope(np.zeros(100), 1000.0, cutoff=600.0)
    with pytest.raises(ValueError, match=r"x has 6 samples; sosfiltfilt needs more than padlen = 6 samples"):
        es.envelope(np.zeros(6), 1000.0, order=1)
