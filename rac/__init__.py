"""rac: adaptive control of kinematically redundant robots (Luo, Ahmad & Zribi, 1992)."""
__version__ = "0.1.0"
