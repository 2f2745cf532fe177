"""Sweeps of the fault grid: the grid and its table and heatmaps, and their execution
(processes or a Dask cluster).
"""
