"""Whole datasets: BOP dataset conversion and model collections at scale."""
