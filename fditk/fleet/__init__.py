"""Fleets of logs on Dask."""
