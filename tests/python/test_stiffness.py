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
