"""The examples in the dsp docstrings run and give what they show."""

from __future__ import annotations

import doctest

import pytest

import mvtest.dsp.campaign
import mvtest.dsp.harmonics
import mvtest.dsp.loads
import mvtest.dsp.spectra


@pytest.mark.parametrize(
    "module", [mvtest.dsp.spectra, mvtest.dsp.harmonics, mvtest.dsp.loads, mvtest.dsp.campaign]
)
def test_docstring_examples(module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
