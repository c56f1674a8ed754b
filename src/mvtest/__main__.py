"""``python -m mvtest``: the same as the ``mvtest`` command."""

from mvtest.cli import main

main()
