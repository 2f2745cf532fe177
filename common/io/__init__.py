"""Run folders (atomic writes, reading back) and the MCAP recording."""
