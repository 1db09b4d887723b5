"""Named experiments: the paper's section 6 as configurations, metrics and reports."""

from .paper import PaperConfig, build_adaptive, reproduce, run_adaptive, adaptive_metrics

__all__ = ["PaperConfig", "build_adaptive", "reproduce", "run_adaptive", "adaptive_metrics"]
