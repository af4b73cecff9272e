"""roadpipe.physics.filters: the cached designs and the zero-phase filter equal scipy's to the bit."""
import numpy as np
import pytest
import scipy.signal

from roadpipe.physics import filters


@pytest.mark.parametrize("shape, axis, padlen", [((4000, 2), 0, 27), ((3852, 2), 0, None),
                                                  ((3, 900), -1, None), ((900,), -1, 0),
                                                  ((900,), 0, 100)])
@pytest.mark.parametrize("design", [(8, 0.2, "lowpass"), (4, (0.1, 0.4), "bandpass"),
                                    (2, 0.05, "highpass")])
def test_sosfiltfilt_equals_scipy(shape, axis, padlen, design):
    x = np.random.default_rng(len(shape) + (padlen or 1)).normal(size=shape)
    sos = filters.butter_sos(*design)
    assert np.array_equal(sos, scipy.signal.butter(*design, output="sos"))
    want = scipy.signal.sosfiltfilt(sos, x, axis=axis, padlen=padlen)
    for _ in range(2):   # the second call takes the cached initial conditions
        assert np.array_equal(filters.sosfiltfilt(sos, x, axis=axis, padlen=padlen), want)


def test_sosfiltfilt_refuses_a_record_shorter_than_the_padding():
    with pytest.raises(ValueError, match="greater than padlen"):
        filters.sosfiltfilt(filters.butter_sos(8, 0.2), np.zeros(27))
