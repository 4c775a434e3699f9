"""Evaluate a dataset the way the paper does: Table I, the t-tests and the figures.

Quick use::

    from pedloc.evaluate import evaluate_dataset, write_evaluation, summarize, format_table
    evaluation = evaluate_dataset("DATASET", method="paper")
    write_evaluation(evaluation, "results")       # estimates.csv, summary.json, figures
    print(format_table(summarize(evaluation)))
"""

from .metrics import (
    METRICS,
    PAPER,
    Describe,
    TTest,
    describe,
    localization_error_cm,
    orientation_error_deg,
    student_t_test,
)
from .report import (
    ESTIMATE_COLUMNS,
    format_method_comparison,
    format_paper_comparison,
    format_table,
    summarize,
    write_estimates_csv,
    write_summary_json,
)
from .results import Evaluation, PickResult
from .run import check_output_dir, evaluate_dataset, example_fit, write_evaluation

__all__ = [
    "ESTIMATE_COLUMNS",
    "METRICS",
    "PAPER",
    "Describe",
    "Evaluation",
    "PickResult",
    "TTest",
    "check_output_dir",
    "describe",
    "evaluate_dataset",
    "example_fit",
    "format_method_comparison",
    "format_paper_comparison",
    "format_table",
    "localization_error_cm",
    "orientation_error_deg",
    "student_t_test",
    "summarize",
    "write_estimates_csv",
    "write_evaluation",
    "write_summary_json",
]
