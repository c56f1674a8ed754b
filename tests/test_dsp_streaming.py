"""mvtest.dsp.streaming: the long-record kernels give their parents' sums, with less work."""

from __future__ import annotations

import numpy as np
import pytest

from mvtest.dsp.harmonics import StreamingHarmonics
from mvtest.dsp.streaming import PhasorHarmonics

FS = 1000.0
SPIN = 12.3456789
ORDERS = (0.5, 1.0, 2.0, 3.7)
LINES = ((0.5, 0.7, 0.2), (1.0, 2.0, 0.5), (2.0, 0.3, -1.9), (3.7, 0.05, 2.8))


def _signal(n, t0=0.0, noise=0.0, seed=0):
    t = t0 + np.arange(n) / FS
    x = 1.5 + sum(a * np.cos(2 * np.pi * o * SPIN * t + p) for o, a, p in LINES)
    return x + noise * np.random.default_rng(seed).standard_normal(n)


def _fit(cls, x, chunk, **kw):
    acc = cls(FS, SPIN, ORDERS, extra_hz=(SPIN * 1.03,), **kw)
    for s in range(0, x.shape[-1], chunk):
        acc.update(x[..., s : s + chunk])
    return acc.result()


@pytest.mark.parametrize("chunk", [1000, 70_001, 300_000])
def test_phasor_harmonics_equal_the_direct_design(chunk):
    # 300 s, several blocks and a partial last one, a time origin and a tacho reference: the
    # rotated design is the direct one to rounding (cos/sin of arguments up to 2e5 rad: 1e-10)
    x = np.vstack([_signal(300_000, 7.25, 0.5, 1), _signal(300_000, 7.25, 0.5, 2)])
    kw = {"t0_s": 7.25, "reference_time_s": 7.31}
    ref, got = _fit(StreamingHarmonics, x, chunk, **kw), _fit(PhasorHarmonics, x, chunk, **kw)
    for r, g in zip(ref, got, strict=True):
        np.testing.assert_allclose(g.amplitude, r.amplitude, rtol=1e-8)
        np.testing.assert_allclose(g.phase_deg, r.phase_deg, rtol=0, atol=1e-6)
        np.testing.assert_allclose(g.snr_db, r.snr_db, rtol=0, atol=1e-6)
        np.testing.assert_allclose(g.noise_amplitude, r.noise_amplitude, rtol=1e-12)


def test_phasor_harmonics_recover_exact_lines():
    # noise-free lines at exact multiples: amplitudes and phases exact to rounding (closed form)
    hs = _fit(PhasorHarmonics, _signal(200_000), 65_537)
    for h, (o, a, p) in zip(hs, LINES, strict=True):
        assert h.order == o and h.amplitude == pytest.approx(a, rel=1e-9)
        assert abs((h.phase_deg - np.rad2deg(p) + 180) % 360 - 180) < 1e-6


def test_phasor_harmonics_table_grows_with_the_chunks():
    # a small first chunk keeps a small phase-0 table; a longer one later rebuilds it
    x = _signal(200_000, 0.0, 0.5, 3)
    ref = _fit(StreamingHarmonics, x, 200_000)
    acc = PhasorHarmonics(FS, SPIN, ORDERS, extra_hz=(SPIN * 1.03,))
    for a, b in ((0, 500), (500, 1200), (1200, 150_000), (150_000, 200_000)):
        acc.update(x[a:b])
    assert acc._a0.shape[0] == PhasorHarmonics._BLOCK
    for r, g in zip(ref, acc.result(), strict=True):
        assert g.amplitude == pytest.approx(r.amplitude, rel=1e-8)
        assert abs(g.phase_deg - r.phase_deg) < 1e-6
