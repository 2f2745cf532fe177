"""Messages, the seeded fault models and the network configuration, the session handshake,
and the transport (the only code that imports zenoh).
"""
