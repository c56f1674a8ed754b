"""Streaming kernels for long records: the same sums as their parents, with less work per sample.

:class:`PhasorHarmonics` is :class:`mvtest.dsp.harmonics.StreamingHarmonics` whose design
matrix (the mean, then ``cos`` and ``sin`` of every line at each sample) is not evaluated sample
by sample: a block of ``_BLOCK`` samples starting at sample i0 is the phase-0 block's design
rotated by each line's phase at i0, ``cos(θ + φ_k) = cos θ cos φ_k − sin θ sin φ_k`` (and the
same for ``sin``), so its sums are the phase-0 sums rotated, and a block costs one product of
the samples with the phase-0 design instead of ``2 × lines`` trigonometric evaluations and a
Gram product per sample. The least-squares sums are the same to rounding
(tests/test_dsp_streaming.py).
"""

from __future__ import annotations

import numpy as np

from mvtest.dsp.harmonics import StreamingHarmonics


class PhasorHarmonics(StreamingHarmonics):
    """:class:`~mvtest.dsp.harmonics.StreamingHarmonics` with the design from rotated phasors.

    Same parameters, results and errors; memory: one block's design (the chunk length, at
    most ``_BLOCK``, × (1 + 2 lines) floats: 6.8 MiB for six lines).
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._a0: np.ndarray | None = None
        self._g0: np.ndarray | None = None

    def _rotation(self, i0: int) -> np.ndarray:
        """M with ``design(i0) = design(0) @ M``: each line's (cos, sin) pair rotated.

        The angle is the line's phase at sample i0 (time ``t0 + i0 / fs``), taken in cycles
        reduced to [0, 1) so that it is as precise late in a long record as at its start.
        """
        cycles = (self._fit_hz * self.t0_s) % 1.0 + (self._fit_hz * (i0 / self.fs_hz)) % 1.0
        theta = 2.0 * np.pi * cycles
        c, s = np.cos(theta), np.sin(theta)
        n = 1 + 2 * self._fit_hz.size
        rot = np.zeros((n, n))
        rot[0, 0] = 1.0
        j = np.arange(self._fit_hz.size)
        rot[1 + 2 * j, 1 + 2 * j] = c
        rot[2 + 2 * j, 1 + 2 * j] = -s
        rot[1 + 2 * j, 2 + 2 * j] = s
        rot[2 + 2 * j, 2 + 2 * j] = c
        return rot

    def update(self, chunk) -> None:
        """Add the next chunk, shape (m,) or (channels, m), contiguous with the previous one.

        Per block: ``G += Mᵀ G₀ M`` and ``b += Mᵀ (A₀ᵀ x)`` with A₀ the phase-0 design and
        G₀ its Gram matrix (both computed once): the direct design's sums, rotated.
        """
        arr2 = self._accept(chunk)
        if arr2 is None:
            return
        m = arr2.shape[1]
        block = min(self._BLOCK, m)
        if self._a0 is None or self._a0.shape[0] < block:
            # the design of a block starting at phase 0, once (as long as the chunks, at most
            # _BLOCK: small chunks keep a small table)
            t0, self.t0_s = self.t0_s, 0.0
            try:
                self._a0 = StreamingHarmonics._design(self, 0, block)
            finally:
                self.t0_s = t0
            self._g0 = self._a0.T @ self._a0
        block = self._a0.shape[0]
        for s in range(0, m, block):
            e = min(m, s + block)
            a0 = self._a0[: e - s]
            g0 = self._g0 if e - s == block else a0.T @ a0
            rot = self._rotation(self.n_samples + s)
            self._G += rot.T @ g0 @ rot
            self._b += rot.T @ (a0.T @ arr2[:, s:e].T)
        self.n_samples += m
