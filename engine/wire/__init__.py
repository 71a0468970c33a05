"""The engine's links over the network: the formats and transports a real cell's PC speaks."""
