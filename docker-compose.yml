# SwarmPath across three lab machines, secured: one profile per machine, each with its own Zenoh router
# (the official eclipse/zenoh image) and its services, host networking, mutual TLS and access control.
#
# Once, on any machine (then copy /etc/swarmpath to the same path on the other two):
#   swarmpath secure init /etc/swarmpath/lab --hosts mocap=10.0.0.2 radio=10.0.0.3 ws=10.0.0.4
#   cp my-scenario.yaml /etc/swarmpath/scenario.yaml; cp crazyflies.yaml /etc/swarmpath/crazyflies.yaml
# Then, on each machine:
#   docker compose --profile mocap up -d        # next to the motion-capture system
#   docker compose --profile radio up -d        # the machine with the Crazyradios
#   docker compose --profile workstation up -d  # the dashboard: http://127.0.0.1:8080 on that machine
#   docker compose --profile workstation --profile ros2 up -d   # with the swarm in ROS 2 on its DDS (RViz, ros2 bag)
# Fly from the workstation:
#   swarmpath cmd takeoff --zenoh-config /etc/swarmpath/lab/operator.json5    (start, land, estop)
# The routers listen only on their host's lab address and loopback, TLS only; services listen nowhere.
# See docs/deployment.md. Without a registry: `make image` builds swarmpath:latest on a base
# made from Debian's packages, and docker-compose.router.yml runs the routers from it. tests/test_compose.py checks
# this file against the Compose specification; tests/test_compose_up.py brings it up (with docker-compose.sim.yml).

x-swarmpath: &swarmpath
  build: .
  image: swarmpath:latest
  network_mode: host
  restart: unless-stopped
  volumes: ["/etc/swarmpath:/etc/swarmpath:ro"]
  # the flight-critical services run SCHED_RR with their memory locked (shared/realtime.py); the dashboard
  # does not use it. Without these they fly at normal priority and say so (docs/timing.md).
  # The capabilities alone suffice (they override RLIMIT_RTPRIO and RLIMIT_MEMLOCK); raising those limits
  # instead fails to start the container where the engine itself may not raise them (seen on a CI machine)
  cap_add: [SYS_NICE, IPC_LOCK]

x-router: &router
  image: eclipse/zenoh:1.10.2
  network_mode: host
  restart: unless-stopped
  volumes: ["/etc/swarmpath:/etc/swarmpath:ro"]

services:
  router-mocap:
    <<: *router
    profiles: [mocap]
    command: ["-c", "/etc/swarmpath/lab/router-mocap.json5"]

  mocap:
    <<: *swarmpath
    profiles: [mocap]
    depends_on: [router-mocap]
    command: ["swarmpath-mocap", "--zenoh-config", "/etc/swarmpath/lab/mocap.json5",
              "--scenario", "/etc/swarmpath/scenario.yaml",
              "--source", "motioncapture", "--type", "vicon", "--hostname", "10.0.0.10"]
    healthcheck:
      test: ["CMD", "swarmpath", "status", "--zenoh-config", "/etc/swarmpath/lab/operator.json5",
             "--require", "mocap"]
      interval: 10s
      timeout: 15s  # swarmpath status takes 4-5 s in a container here (its start, TLS, the query)
      retries: 3

  router-radio:
    <<: *router
    profiles: [radio]
    command: ["-c", "/etc/swarmpath/lab/router-radio.json5"]

  radio:
    <<: *swarmpath
    profiles: [radio]
    depends_on: [router-radio]
    devices: ["/dev/bus/usb:/dev/bus/usb"]
    stop_grace_period: 25s  # told to stop, the bridge lands every drone still up (20 s at most)
    command: ["swarmpath-radio", "--zenoh-config", "/etc/swarmpath/lab/radio.json5",
              "--scenario", "/etc/swarmpath/scenario.yaml",
              "--backend", "cflib", "--crazyflies", "/etc/swarmpath/crazyflies.yaml"]
    healthcheck:
      test: ["CMD", "swarmpath", "status", "--zenoh-config", "/etc/swarmpath/lab/operator.json5",
             "--require", "radio"]
      interval: 10s
      timeout: 15s  # swarmpath status takes 4-5 s in a container here (its start, TLS, the query)
      retries: 3

  router-ws:
    <<: *router
    profiles: [workstation]
    command: ["-c", "/etc/swarmpath/lab/router-ws.json5"]

  planner:
    <<: *swarmpath
    profiles: [workstation]
    depends_on: [router-ws]
    command: ["swarmpath-planner", "--zenoh-config", "/etc/swarmpath/lab/planner.json5",
              "--scenario", "/etc/swarmpath/scenario.yaml"]
    healthcheck:
      test: ["CMD", "swarmpath", "status", "--zenoh-config", "/etc/swarmpath/lab/operator.json5",
             "--require", "planner"]
      interval: 10s
      timeout: 15s  # swarmpath status takes 4-5 s in a container here (its start, TLS, the query)
      retries: 3

  follower:
    <<: *swarmpath
    profiles: [workstation]
    depends_on: [router-ws]
    command: ["swarmpath-follower", "--zenoh-config", "/etc/swarmpath/lab/follower.json5",
              "--scenario", "/etc/swarmpath/scenario.yaml"]
    healthcheck:
      test: ["CMD", "swarmpath", "status", "--zenoh-config", "/etc/swarmpath/lab/operator.json5",
             "--require", "follower"]
      interval: 10s
      timeout: 15s  # swarmpath status takes 4-5 s in a container here (its start, TLS, the query)
      retries: 3

  dashboard:
    <<: *swarmpath
    profiles: [workstation]
    depends_on: [router-ws]
    command: ["swarmpath-dashboard", "--zenoh-config", "/etc/swarmpath/lab/dashboard.json5",
              "--scenario", "/etc/swarmpath/scenario.yaml",
              "--host", "127.0.0.1", "--port", "8080", "--record-dir", "/runs", "--record-now"]
    volumes: ["/etc/swarmpath:/etc/swarmpath:ro", "./runs:/runs"]
    healthcheck:
      test: ["CMD", "swarmpath", "status", "--zenoh-config", "/etc/swarmpath/lab/operator.json5",
             "--require", "dashboard"]
      interval: 10s
      timeout: 15s  # swarmpath status takes 4-5 s in a container here (its start, TLS, the query)
      retries: 3

  ros2:  # on the workstation, beside its router; a profile of its own: its image is 240 MB larger
    <<: *swarmpath
    profiles: [ros2]
    build: {context: ., args: {EXTRAS: ros2}}  # the image with ROS 2 Jazzy's rclpy and messages (about 240 MB more)
    image: swarmpath-ros2:latest
    depends_on: [router-ws]
    # Fast DDS passes messages between processes of one host through shared memory: a container in the host's
    # network but not its IPC namespace is seen as on this host, and then hears nothing
    ipc: host
    # this machine's DDS only, on the lab's domain (ROS_DOMAIN_ID, default 0); --ros2-network reaches the subnet
    # (docs/ros2.md)
    environment: {ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-0}", ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST}
    cap_add: []
    command: ["swarmpath-ros2", "--zenoh-config", "/etc/swarmpath/lab/ros2.json5",
              "--scenario", "/etc/swarmpath/scenario.yaml"]
    healthcheck:
      test: ["CMD", "swarmpath", "status", "--zenoh-config", "/etc/swarmpath/lab/operator.json5",
             "--require", "ros2"]
      interval: 10s
      timeout: 15s  # swarmpath status takes 4-5 s in a container here (its start, TLS, the query)
      retries: 3
