"""Equality tests against a frozen reference: see README.md in this folder.

``adapters`` builds the same scenario with the reference (``nhpbc_ref``,
imported as a top-level package from this folder) and with ``nhpbc``.
"""
