"""The co-simulation master and the analysis tools around it (fmpy, numpy, matplotlib, dask)."""

__version__ = "0.1.0"
