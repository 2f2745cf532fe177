"""Every numba kernel (the redundancy planner, the in-process runs) and the code that
decides where a kernel applies.
"""
