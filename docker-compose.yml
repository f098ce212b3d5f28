# The SwarmPath services as containers on one Docker network, around one Zenoh router.
# Send mission commands from the host with: swarmpath cmd takeoff --connect tcp/127.0.0.1:7447
x-service: &service
  build: .
  image: swarmpath:latest
  depends_on: [router]
  restart: "no"


services:
  router:
    build: .
    image: swarmpath:latest
    command: ["swarmpath", "router", "--listen", "tcp/0.0.0.0:7447"]
    ports: ["7447:7447"]

  planner:
    <<: *service
    command: ["swarmpath-planner", "--connect", "tcp/router:7447", "--scenario", "scenarios/gate.yaml"]

  follower:
    <<: *service
    command: ["swarmpath-follower", "--connect", "tcp/router:7447", "--scenario", "scenarios/gate.yaml"]

  mocap:
    <<: *service
    command: ["swarmpath-mocap", "--connect", "tcp/router:7447", "--scenario", "scenarios/gate.yaml",
              "--source", "sim"]

  radio:
    <<: *service
    command: ["swarmpath-radio", "--connect", "tcp/router:7447", "--scenario", "scenarios/gate.yaml",
              "--backend", "sim"]

  dashboard:
    <<: *service
    command: ["swarmpath-dashboard", "--connect", "tcp/router:7447", "--host", "0.0.0.0", "--port", "8080",
              "--record-dir", "/runs", "--record-now"]
    ports: ["127.0.0.1:8080:8080"]
    volumes: ["./runs:/runs"]
