"""The demo's wiring: the simulated shop, the learned services and the robot closed into one
loop, in one process (:mod:`netrobot.demo.closed_loop`, for tests) or as processes
(``netrobot demo``). The one place outside :mod:`netrobot.sim` that joins the simulator to
the production services."""
