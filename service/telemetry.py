"""Prometheus metrics, one registry per app."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram


class Telemetry:
    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        self.analyses = Counter("pimech_analyses", "Analyses actually computed", registry=self.registry)
        self.cache_hits = Counter("pimech_cache_hits", "Reports served from the cache or an "
                                  "identical in-flight analysis", registry=self.registry)
        self.requests = Histogram("pimech_request_seconds", "Request latency by route and status",
                                  ["route", "method", "status"], registry=self.registry,
                                  buckets=(0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1,
                                           0.25, 0.5, 1, 2.5, 5, 10, 30))
        self.analysis_seconds = Histogram("pimech_analysis_seconds", "Time to analyse one object",
                                          registry=self.registry,
                                          buckets=(0.05, 0.1, 0.25, 0.5, 1, 2, 5, 10, 30, 60))
        self.poses = Counter("pimech_poses", "Poses converted", ["operation"], registry=self.registry)
        self.timeouts = Counter("pimech_analysis_timeouts", "Analyses stopped at their time budget",
                                registry=self.registry)
        self.disconnects = Counter("pimech_client_disconnects", "Clients that left before their request was "
                                   "read or answered", registry=self.registry)
        self.body_bytes = Gauge("pimech_request_body_bytes", "Bytes held by request bodies being received",
                                registry=self.registry)
        self.errors = Counter("pimech_internal_errors", "Unexpected errors answered with a 500",
                              registry=self.registry)
        self.token_reloads = Counter("pimech_token_reloads", "Reloads of the tokens file on SIGHUP, by result "
                                     "(failed: the previous tokens stayed in force)", ["result"],
                                     registry=self.registry)
