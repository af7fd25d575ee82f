"""tangleidx: topology-based indexing of two characters in close contact."""
__version__ = "0.1.0"
