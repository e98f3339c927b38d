# The rig emulator and the gateway on the host's vcan0 (host network: SocketCAN and Zenoh
# on loopback are the host's). Host setup: docker/README.md.
services:
  gateway:
    image: localhost/railobs:latest
    network_mode: host
    restart: on-failure
    environment:
      RAILOBS_CHANNEL: vcan0
    stop_signal: SIGTERM
    stop_grace_period: 5s
  rig:
    image: localhost/railobs:latest
    network_mode: host
    entrypoint: ["railobs-sim"]
    command: ["rig", "paper1-case1", "-i", "socketcan", "-c", "vcan0"]
    depends_on: [gateway]
