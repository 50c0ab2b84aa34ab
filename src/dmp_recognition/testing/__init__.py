"""Test doubles and fakes that model the real peers (YARP ports, the VZ4000 relay, the ROS graph).

First-class code, used by the package's own tests, demos and benchmarks: every fake here behaves like the real
peer it stands in for (replies, take-overs, missing acknowledgements, restarts), and says what it does not model.
"""
