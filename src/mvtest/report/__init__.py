"""mvtest.report."""
