"""mvtest.reduce."""
