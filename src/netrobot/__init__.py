"""netrobot: a service robot that learns a shopkeeper's job from a networked sensor shop.

Every service publishes keyed samples over Eclipse Zenoh (see :mod:`netrobot.keys`), every
sample is logged to MCAP (:mod:`netrobot.recording`), and recordings replay to retrain.
"""

__version__ = "0.1.0"
