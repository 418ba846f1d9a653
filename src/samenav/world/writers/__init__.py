"""Writers of the real on-disk formats (docs/formats.md): connectivity, HDF5 features, annotation files.

Every writer is byte-deterministic (no timestamps in HDF5 or gzip headers, fixed key order), so the same seed
gives the same files.
"""
