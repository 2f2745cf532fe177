"""The scenario: its schema (every key's type, default, bounds and meaning), loading and
validating it, and the command-line arguments that choose one.
"""
