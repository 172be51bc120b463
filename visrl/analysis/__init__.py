"""Analysis: experiment grids, block means, final blocks, the thesis' published values, and the tables the notebooks show."""
