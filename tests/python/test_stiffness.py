"""exo.stiffness: the stiffness study's co-contraction and command laws from Python, against
plain numpy definitions (the running window against a convolution on random signals), and the
array and the one-sample forms giving the same numbers bit for bit; each bad input named."""

import numpy as np
import pytest

import exo.stiffness as st


def reference_scale(c, threshold=0.25):
    return np.clip(1.0 - np.asarray(c) / threshold, 0.0, 1.0)


@pytest.mark.parametrize("window", [1, 7, 100, 200])
def test_running_mean_matches_numpy_on_random_signals(window):
    rng = np.random.default_rng(window)
    x = rng.uniform(-0.5, 1.5, 3000)
    got = st.running_mean(x, window)
    sums = np.convolve(x, np.ones(window))[: len(x)]
    counts = np.minimum(np.arange(1, len(x) + 1), window)
    np.testing.assert_allclose(got, sums / counts, rtol=0, atol=1e-9)


def test_co_contraction_is_the_minimum_of_the_normalised_envelopes():
    rng = np.random.default_rng(1)
    fcr, ecr = rng.uniform(0, 50, 500), rng.uniform(0, 80, 500)
    got = st.co_contraction(fcr, ecr, 2.0, 40.0, 3.0, 70.0)
    want = np.minimum((fcr - 2.0) / 38.0, (ecr - 3.0) / 67.0)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
    fcr[10] = np.nan
    assert np.isnan(st.co_contraction(fcr, ecr, 2.0, 40.0, 3.0, 70.0)[10])


@pytest.mark.parametrize("law, window", [("proportional", 1), ("integral-1s", 100), ("integral-2s", 200)])
def test_the_laws_are_the_numpy_definition_and_the_sample_form_equals_the_array_form(law, window):
    rng = np.random.default_rng(7)
    c = np.clip(0.15 + 0.1 * rng.standard_normal(2000), -0.2, 0.8)
    scale, used, status = st.command(law, c)
    mean = np.convolve(c, np.ones(window))[: len(c)] / np.minimum(np.arange(1, len(c) + 1), window)
    np.testing.assert_allclose(used, mean, rtol=0, atol=1e-9)
    np.testing.assert_allclose(scale, reference_scale(mean), rtol=0, atol=1e-9)
    assert set(status) == {"used"}
    one = st.CommandStrategy(law)
    assert one.window == (None if law == "proportional" else window)
    stepped = np.array([one.step(x)[0] for x in c])
    assert np.array_equal(stepped, scale), "the Rust law, bit for bit"


def test_reference_laws_and_any_input_stay_bounded():
    scale, _, _ = st.command("control", [0.0, 0.5])
    assert list(scale) == [0.0, 0.0]
    scale, _, _ = st.command("baseline", [0.0, 0.5])
    assert list(scale) == [1.0, 1.0]
    bad = [np.nan, np.inf, -np.inf, -1e308, 1e308, 0.1, np.nan]
    for law in ("proportional", "integral-1s", "integral-2s"):
        scale, _, status = st.command(law, bad)
        assert ((scale >= 0) & (scale <= 1)).all(), (law, scale)
        assert status == ["rejected", "rejected", "rejected", "clamped", "clamped", "used", "rejected"]
        assert scale[0] == 1.0 and scale[-1] == scale[-2], "a refused sample holds the scale"


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: st.command("stiff", [0.1]), "law must be control, baseline, proportional"),
        (lambda: st.command("integral", [0.1]), "needs window_s"),
        (lambda: st.command("proportional", [0.1], window_s=1.0), "takes no window_s"),
        (lambda: st.command("proportional", [0.1], threshold=0.0), "threshold must be finite and > 0"),
        (lambda: st.command("integral", [0.1], window_s=1e6), "window_s must be"),
        (lambda: st.running_mean([0.1, np.nan], 2), "x[1] is NaN"),
        (lambda: st.running_mean([0.1], 0), "window must be 1 to 10000"),
        (lambda: st.co_contraction([1.0], [1.0, 2.0], 0, 1, 0, 1), "flexor has 1 samples, extensor 2"),
        (lambda: st.co_contraction([1.0], [1.0], 1.0, 0.5, 0, 1), "mvc"),
        (lambda: st.command("proportional", [[0.1]]), "c must be 1-D"),
    ],
)
def test_bad_inputs_raise_value_error_naming_them(call, message):
    with pytest.raises(ValueError, match=None) as e:
        call()
    assert message in str(e.value), str(e.value)


# The study's EMG chain and measures, against SciPy called directly.
import scipy.signal as ss
import scipy.stats


def test_the_band_at_1_khz_is_scipys_20_hz_high_pass_and_scipy_refuses_the_literal_band():
    np.testing.assert_allclose(st.study_band(1000.0), ss.butter(2, 20.0, "highpass", fs=1000.0, output="sos"), atol=1e-12)
    with pytest.raises(ValueError):
        ss.butter(2, [20.0, 500.0], "bandpass", fs=1000.0, output="sos")
    np.testing.assert_allclose(st.study_band(2000.0), ss.butter(2, [20.0, 500.0], "bandpass", fs=2000.0, output="sos"), atol=1e-12)


def test_the_envelope_and_the_median_frequency_match_scipy():
    rng = np.random.default_rng(3)
    raw = rng.standard_normal(8000) * (1.0 + 0.5 * np.sin(np.arange(8000) / 700.0))
    band = ss.sosfiltfilt(ss.butter(2, 20.0, "highpass", fs=1000.0, output="sos"), raw)
    env = ss.sosfiltfilt(ss.butter(2, 5.0, "low", fs=1000.0, output="sos"), np.abs(band))[::10]
    np.testing.assert_allclose(st.envelope_100hz(raw), env, rtol=0, atol=1e-9)
    f, p = ss.welch(band, fs=1000.0, nperseg=1000, noverlap=500)
    inside = (f >= 20.0) & (f <= 500.0)
    f, p = f[inside], p[inside]
    cum = np.concatenate([[0.0], np.cumsum((p[1:] + p[:-1]) / 2 * np.diff(f))])
    j = np.searchsorted(cum, cum[-1] / 2) - 1
    median = f[j] + (cum[-1] / 2 - cum[j]) / (cum[j + 1] - cum[j]) * (f[j + 1] - f[j])
    assert st.median_frequency_of(raw) == pytest.approx(median, abs=1e-9)


def test_task_error_metabolic_cost_and_slope():
    rng = np.random.default_rng(5)
    w, t = rng.standard_normal(300), rng.standard_normal(300)
    assert st.task_error(w, t) == pytest.approx(np.sqrt(np.mean((w - t) ** 2)), abs=1e-12)
    assert st.metabolic_cost(w, t) == pytest.approx(np.sum(w**2 + t**2), rel=1e-13)
    y = 60 + 0.7 * np.arange(7) + rng.standard_normal(7)
    assert st.regression_slope(y) == pytest.approx(scipy.stats.linregress(np.arange(1, 8), y).slope, abs=1e-12)
    with pytest.raises(ValueError, match="a slope needs 2 values"):
        st.regression_slope([1.0])
    with pytest.raises(ValueError, match="a multiple of 100 Hz"):
        st.envelope_100hz(np.zeros(2000), fs=1050.0)
