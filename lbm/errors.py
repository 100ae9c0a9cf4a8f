"""Exceptions of the lattice solver (no heavy imports, so any front end can catch them)."""


class LatticeInstability(RuntimeError):
    """The lattice state became unphysical; the message names step, cell, cause and fix."""
