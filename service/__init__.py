"""The pimech HTTP service (FastAPI), installed as ``pimech_service``; needs the ``service`` extra."""
