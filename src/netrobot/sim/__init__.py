"""The camera-shop simulator: scenarios, people, speech with recognition errors, ceiling depth.

Everything here is pure (no bus, no files except scenario loading) and deterministic for a seed;
:mod:`netrobot.sim.batch` and :mod:`netrobot.sim.live` put its output on MCAP or the bus.
"""
