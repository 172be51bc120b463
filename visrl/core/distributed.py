"""Moved: the Dask map is :mod:`visrl.analysis.cluster`, the sweep check :func:`visrl.core.validation.check_sweep`.

This name stays only until ``visrl.room.engine`` stops importing it (branch room); then this file goes.
"""

from visrl.core.validation import check_sweep  # noqa: F401  (re-exported for room.engine until the merge)
