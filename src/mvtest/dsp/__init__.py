"""mvtest.dsp."""
