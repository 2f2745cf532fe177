"""The figures of a run, of comparisons and of the scene."""
