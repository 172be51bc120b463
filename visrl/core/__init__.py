"""Core services: seeded streams, parameter validation, statistics over runs, atomic files, notebook helpers."""
