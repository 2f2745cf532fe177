"""The meeting-point planners (redundancy, Lagrange, global), their frozen parameters and
results, and the approach profile zd(t).
"""
