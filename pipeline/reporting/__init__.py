"""Report stage: dataset -> reports/<sweep>/index.html with PNG/SVG figures and CSV tables.

Reads the dataset and its attributes only (:mod:`pipeline.analysis.scenes`)."""

from .build import check_report_dir, is_current, is_current_file, make_report, preload, report_source

__all__ = ["check_report_dir", "is_current", "is_current_file", "make_report", "preload", "report_source"]
