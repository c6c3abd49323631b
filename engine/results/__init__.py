"""The results directory: its one owner. ``store`` writes it (chunks, merge, arrays), ``reader`` opens it."""

from herringbone.results.reader import Results as Results  # noqa: A004
from herringbone.results.reader import is_results_dir as is_results_dir
from herringbone.results.reader import open as open
