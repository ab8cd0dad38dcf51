"""Benchmarks: suites of sessions, accuracy against truth and peers, speed, cross-checks.

Imports anything; imported by nothing but the CLI's ``nlosloc bench`` (enforced by
``lint-imports``, see ``pyproject.toml``). Needs the ``[bench]`` extra.
"""
