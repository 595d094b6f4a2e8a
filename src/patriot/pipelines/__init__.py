"""Pipelines: a time step's camera frames → per-asset deck poses (SPEC 5).

Each pipeline is built by a plain function from its options (no registry of strings beyond the
name → builder dict in :mod:`patriot.pipelines.registry`).
"""
