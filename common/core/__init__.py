"""What every other package stands on: the exception tree, the registries of names,
statistics, the watchdog, the key expressions of a pair.
"""
