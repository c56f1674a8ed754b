"""mvtest.model."""
