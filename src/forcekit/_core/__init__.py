"""What every stage shares: errors, validation, atomic I/O, tables, lazy imports, numerics.

The package is private to forcekit; its modules are imported by name
(``from .._core.errors import ParameterError``) by the stages above it.
"""
