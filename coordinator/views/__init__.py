"""Live views over Foxglove's WebSocket protocol, the viewer that joins a pair, and the
browser replay.
"""
