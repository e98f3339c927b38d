"""The railobs gateway daemon.

It receives the rig's CAN frames, runs its observers at a fixed rate and
publishes the estimates on CAN and Zenoh. ``railobs-gateway --help`` lists its
commands; :mod:`railobs_gateway.core` is the tick without threads or I/O.
"""
