"""The railobs gateway daemon.

Only the distribution's packaging exists so far: the daemon (CAN receive,
fixed-rate observer loop, CAN and Zenoh publishing) arrives with the gateway
issue. Nothing here is importable as a command yet, on purpose.
"""
