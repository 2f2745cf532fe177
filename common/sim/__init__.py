"""The plants (kinematic, MuJoCo physics), the MuJoCo scene, the in-process driver, the
recorder and the run summary.
"""
