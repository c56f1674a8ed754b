"""mvtest.io."""
