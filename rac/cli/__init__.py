"""The ``rac`` command line: :func:`main` (``main.py``) builds the parser from one module per
command (``info``, ``reproduce``, ``simulate``, ``view``, ``bench``), ``_args`` holds the
option types and ``_view`` the ``--view`` option of the commands that simulate.

The top layer: may import every other package of rac; nothing imports it.
"""

from .main import main

__all__ = ["main"]
