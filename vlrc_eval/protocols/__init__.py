"""Protocols: one module per command, ``Config`` (frozen) -> ``run(config)`` -> ``Result``.

Each protocol module that supports ``merge`` exposes ``merge_results(results) -> Result``.
"""
