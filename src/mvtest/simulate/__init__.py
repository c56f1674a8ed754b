"""mvtest.simulate."""
