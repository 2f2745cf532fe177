"""The distributed run: the central unit (coordinator), the driver that spawns and tears
down the agents, and the transport's ping-pong.
"""
