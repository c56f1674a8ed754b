r"""mvtest — microvibration test pipeline for spacecraft reaction and momentum wheels.

Layers (imports point downward only)::

    cli  ->  report  ->  reduce  ->  dsp
                 \\          \\->  io (readers, manifest, store)
                  \\-> model (physics: no I/O, no plotting)
    simulate -> model, io (writers)

``dsp`` and ``model`` import nothing from the rest of mvtest except
:mod:`mvtest.errors` and :mod:`mvtest.units`.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("mvtest")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
