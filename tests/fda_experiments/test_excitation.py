"""Excitation signals (fda_experiments.excitation) against the properties that define them: a
maximum-length sequence repeats after 2^n − 1 bits with 2^(n−1) ones in each period; a
multisine has its power in its band only and its peak at the amplitude asked for."""
import numpy as np
import pytest
from fda_experiments.excitation import (PRBS_TAPS, ExcitationSpec, excitation, multisine,
                                        prbs_bits)


@pytest.mark.parametrize('order', sorted(PRBS_TAPS))
def test_every_register_gives_a_maximum_length_sequence(order):
    n = 2 ** order - 1
    bits = prbs_bits(order, 2 * n, seed=5)
    np.testing.assert_array_equal(bits[:n], bits[n:])          # period n ...
    assert all(not np.array_equal(bits[:n], np.roll(bits[:n], s)) for s in range(1, n))
    assert bits[:n].sum() == 2 ** (order - 1)                  # ... with 2^(n-1) ones


def test_prbs_holds_each_bit_and_stays_at_mean_plus_minus_amplitude():
    spec = ExcitationSpec(kind='prbs', mean=1.0, amplitude=0.5, limits=(0.0, 2.0), hold=4,
                          order=5)
    u = excitation(spec, 200)
    assert set(np.round(u, 12)) == {0.5, 1.5}
    changes = np.flatnonzero(np.diff(u)) + 1
    assert all(c % 4 == 0 for c in changes)                   # switches on bit boundaries


def test_a_multisine_puts_its_power_in_its_band_with_its_peak_at_the_amplitude():
    steps, period = 2000, 0.01                                 # 20 s: harmonics of 0.05 Hz
    spec = ExcitationSpec(kind='multisine', amplitude=2.0, limits=(-3.0, 3.0), period=period,
                          f_min=0.5, f_max=3.0)
    u = excitation(spec, steps)
    assert np.max(np.abs(u)) == pytest.approx(2.0, abs=1e-12)
    power = np.abs(np.fft.rfft(u)) ** 2
    freqs = np.fft.rfftfreq(steps, period)
    inside = (freqs >= 0.5 - 1e-9) & (freqs <= 3.0 + 1e-9)
    assert power[~inside].sum() < 1e-20 * power[inside].sum()
    assert np.count_nonzero(power[inside] > 1e-6 * power.max()) == 51   # 0.5, 0.55 … 3.0 Hz
    # Schroeder's phases keep the crest factor (peak / rms) far below the sqrt(2 n) of aligned
    # phases
    assert np.max(np.abs(u)) / np.sqrt(np.mean(u ** 2)) < 2.0
    np.testing.assert_allclose(multisine(steps, period=period, f_min=0.5, f_max=3.0) * 2.0, u)


@pytest.mark.parametrize('kwargs, field', [
    ({'kind': 'chirp'}, 'kind'),
    ({'amplitude': 0.0}, 'amplitude'),
    ({'mean': 0.5, 'amplitude': 1.0, 'limits': (-1.0, 1.0)}, 'amplitude'),
    ({'hold': 0}, 'hold'),
    ({'order': 8}, 'order'),
    ({'kind': 'multisine', 'f_min': 1.0, 'f_max': 80.0}, 'f_max'),
])
def test_bad_specs_are_refused_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=f'^{field}:'):
        ExcitationSpec(**kwargs)
