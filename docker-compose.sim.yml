# A rehearsal of the three-machine deployment on one host, before hardware day: docker-compose.yml as it is
# (its secure configs, mutual TLS and access rules, profiles, healthchecks, capabilities and volumes), with the
# radio bridge flying simulated drones, the mocap bridge reading their simulated poses, and the three machines'
# routers on loopback addresses of their own (127.0.0.2 mocap, 127.0.0.3 radio, 127.0.0.4 workstation), each
# machine's services on its own router. The routers run `swarmpath router` from SwarmPath's image (the
# same config files; no image registry needed).
#
#   swarmpath secure init $SWARMPATH_ETC/lab --hosts mocap=127.0.0.2 radio=127.0.0.3 ws=127.0.0.4
#   cp scenarios/gate.yaml $SWARMPATH_ETC/scenario.yaml
#   make image
#   docker compose -f docker-compose.yml -f docker-compose.sim.yml \
#     --profile mocap --profile radio --profile workstation up -d
#   swarmpath cmd takeoff --zenoh-config $SWARMPATH_ETC/lab/operator.json5 --connect tls/127.0.0.4:7447
#
# SWARMPATH_ETC (default /etc/swarmpath) holds lab/ and scenario.yaml; SWARMPATH_RUNS (default ./runs) gets the
# recordings; SWARMPATH_DASHBOARD_PORT (default 8080) is the dashboard's port on 127.0.0.1.

x-etc: &etc "${SWARMPATH_ETC:-/etc/swarmpath}:/etc/swarmpath:ro"
x-lab: &lab "${SWARMPATH_ETC:-/etc/swarmpath}/lab:${SWARMPATH_ETC:-/etc/swarmpath}/lab:ro"
# (the lab's configs name their keys by the path secure init was given: the lab is at that path too)
x-router: &router
  image: swarmpath:latest
  volumes: [*etc, *lab]

services:
  router-mocap:
    <<: *router
    command: ["swarmpath", "router", "--zenoh-config", "/etc/swarmpath/lab/router-mocap.json5",
              "--listen", "tls/127.0.0.2:7447"]

  mocap:
    volumes: [*etc, *lab]
    command: ["swarmpath-mocap", "--zenoh-config", "/etc/swarmpath/lab/mocap.json5", "--connect",
              "tls/127.0.0.2:7447", "--scenario", "/etc/swarmpath/scenario.yaml", "--source", "sim"]
    healthcheck:
      test: ["CMD", "swarmpath", "status", "--zenoh-config", "/etc/swarmpath/lab/operator.json5",
             "--connect", "tls/127.0.0.2:7447", "--require", "mocap"]

  router-radio:
    <<: *router
    command: ["swarmpath", "router", "--zenoh-config", "/etc/swarmpath/lab/router-radio.json5",
              "--listen", "tls/127.0.0.3:7447"]

  radio:
    volumes: [*etc, *lab]
    devices: ["/dev/null:/dev/bus/usb"]  # no Crazyradio: nothing of the host's USB is handed in
    command: ["swarmpath-radio", "--zenoh-config", "/etc/swarmpath/lab/radio.json5", "--connect",
              "tls/127.0.0.3:7447", "--scenario", "/etc/swarmpath/scenario.yaml", "--backend", "sim"]
    healthcheck:
      test: ["CMD", "swarmpath", "status", "--zenoh-config", "/etc/swarmpath/lab/operator.json5",
             "--connect", "tls/127.0.0.3:7447", "--require", "radio"]

  router-ws:
    <<: *router
    command: ["swarmpath", "router", "--zenoh-config", "/etc/swarmpath/lab/router-ws.json5",
              "--listen", "tls/127.0.0.4:7447"]

  planner:
    volumes: [*etc, *lab]
    command: ["swarmpath-planner", "--zenoh-config", "/etc/swarmpath/lab/planner.json5", "--connect",
              "tls/127.0.0.4:7447", "--scenario", "/etc/swarmpath/scenario.yaml"]
    healthcheck:
      test: ["CMD", "swarmpath", "status", "--zenoh-config", "/etc/swarmpath/lab/operator.json5",
             "--connect", "tls/127.0.0.4:7447", "--require", "planner"]

  follower:
    volumes: [*etc, *lab]
    command: ["swarmpath-follower", "--zenoh-config", "/etc/swarmpath/lab/follower.json5", "--connect",
              "tls/127.0.0.4:7447", "--scenario", "/etc/swarmpath/scenario.yaml"]
    healthcheck:
      test: ["CMD", "swarmpath", "status", "--zenoh-config", "/etc/swarmpath/lab/operator.json5",
             "--connect", "tls/127.0.0.4:7447", "--require", "follower"]

  dashboard:
    volumes: [*etc, *lab, "${SWARMPATH_RUNS:-./runs}:/runs"]
    command: ["swarmpath-dashboard", "--zenoh-config", "/etc/swarmpath/lab/dashboard.json5", "--connect",
              "tls/127.0.0.4:7447", "--scenario", "/etc/swarmpath/scenario.yaml", "--host", "127.0.0.1",
              "--port", "${SWARMPATH_DASHBOARD_PORT:-8080}", "--record-dir", "/runs", "--record-now"]
    healthcheck:
      test: ["CMD", "swarmpath", "status", "--zenoh-config", "/etc/swarmpath/lab/operator.json5",
             "--connect", "tls/127.0.0.4:7447", "--require", "dashboard"]

  ros2:
    volumes: [*etc, *lab]
    command: ["swarmpath-ros2", "--zenoh-config", "/etc/swarmpath/lab/ros2.json5", "--connect",
              "tls/127.0.0.4:7447", "--scenario", "/etc/swarmpath/scenario.yaml"]
    healthcheck:
      test: ["CMD", "swarmpath", "status", "--zenoh-config", "/etc/swarmpath/lab/operator.json5",
             "--connect", "tls/127.0.0.4:7447", "--require", "ros2"]
