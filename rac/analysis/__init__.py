"""Analysis of the closed loop: the zero dynamics of section 5 (the self-motion manifold,
its equilibria and their stability).

May import :mod:`rac.task`, :mod:`rac.robot` and the shared modules; nothing above it.
"""
