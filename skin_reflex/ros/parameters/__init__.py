"""
Every node's parameters, in one place.

- ``tables``: each node's parameters as one table of rows (name, default, description,
  range or choices, read-only); the one source of what a node declares.
- ``schema``: a row and how a node declares a table of them (``declare_table``), the
  ``Settings`` it reads them by, and the values that stand for something at start.
- ``documents``: ``config/skin_reflex.yaml`` and ``doc/parameters.md``, written from the
  tables (``python -m skin_reflex params [--markdown]``).
- ``overrides``: a ``-p`` on the command line that a parameter file's entry hides,
  said at start.
"""
