"""The CAN frame layer: the DBC (``dbc/railobs.dbc``), the codec and the channel maps.

Frames become typed readings at this edge (:mod:`railobs.canbus.codec`) and
estimates become frames here too; nothing past it sees a signal name. The
library never talks to a bus itself: python-can lives in the simulator and
the gateway.
"""
