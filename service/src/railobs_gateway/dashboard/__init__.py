"""The browser dashboard: a Zenoh subscription's fleet state (:mod:`.fleet`), served with
its page and a WebSocket (:mod:`.server`); ``railobs-gateway dashboard`` runs it."""
