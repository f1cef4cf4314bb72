"""Helpers the tests share: paths, the co-simulation helper, reference solutions, the
reference study's figures, today's pinned figures and the broken-FMU factory.

pytest puts ``tests/`` on ``sys.path`` (``pythonpath`` in pyproject.toml), so a test imports
them as ``from support.cosim import cosim``. Fixtures stay in ``tests/conftest.py``.
"""
