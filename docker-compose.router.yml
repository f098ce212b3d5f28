# For a lab whose machines cannot pull eclipse/zenoh: the routers run `swarmpath router` from SwarmPath's own
# image (`make image`), with the same config files. Add it after docker-compose.yml:
#   docker compose -f docker-compose.yml -f docker-compose.router.yml --profile radio up -d
services:
  router-mocap:
    image: swarmpath:latest
    command: ["swarmpath", "router", "--zenoh-config", "/etc/swarmpath/lab/router-mocap.json5"]
  router-radio:
    image: swarmpath:latest
    command: ["swarmpath", "router", "--zenoh-config", "/etc/swarmpath/lab/router-radio.json5"]
  router-ws:
    image: swarmpath:latest
    command: ["swarmpath", "router", "--zenoh-config", "/etc/swarmpath/lab/router-ws.json5"]
