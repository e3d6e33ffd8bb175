"""MCAP recording, reading, recovery and replay of the netrobot bus."""
