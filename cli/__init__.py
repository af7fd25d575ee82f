"""The `tangleidx` command-line application (installed as the package ``tangleidx_cli``)."""
