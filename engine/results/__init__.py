"""The results directory: its one owner. ``store`` writes it (chunks, merge, arrays), ``reader`` opens it."""

from herringbone.results.reader import Results as Results, is_results_dir as is_results_dir, open as open  # noqa: A004
