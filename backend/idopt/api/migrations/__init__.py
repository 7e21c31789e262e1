"""Alembic migrations of the service database (run by :mod:`idopt.api.migrate`)."""
