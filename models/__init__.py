"""Robot model files (``*.toml``, documented in ``README.md``), shipped as the package data
``workbench.models``: in the repository ``workbench/models`` is a link to this directory."""
