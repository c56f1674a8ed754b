"""mvtest.io.readers."""
