"""q-model force-fluctuation pipeline: sweep spec -> plan -> tasks -> kernel -> statistics -> dataset -> report."""

__version__ = "0.1.0"
