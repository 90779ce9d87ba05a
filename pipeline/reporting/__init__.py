"""Report stage: dataset -> reports/<sweep>/index.html with PNG/SVG figures and CSV tables.

Reads the dataset and its attributes only (:mod:`pipeline.analysis.scenes`)."""

from .build import is_current, is_current_file, make_report, preload

__all__ = ["is_current", "is_current_file", "make_report", "preload"]
