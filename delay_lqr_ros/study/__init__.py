"""Parametric robustness studies: many cases crossed from a spec, run on Dask, kept in Parquet.

Needs the ``study`` extra (dask, distributed, pyarrow); :mod:`.spec`,
:mod:`.cases` and :mod:`.methods` need only the core.
"""
