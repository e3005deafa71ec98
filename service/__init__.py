"""The pimech HTTP service (FastAPI); needs the ``service`` extra."""
