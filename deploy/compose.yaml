# A site with three simulated robots on one room (room7x4-onwall-2src and
# room7x4-mixed have the same walls and source bodies: one prior map; the
# third robot drives the first with another seed), and the viewer served by the
# server. The server has auth on (examples/auth mounted); the agents stream
# with their tokens.
#   podman-compose -f deploy/compose.yaml up -d        (build first: see Containerfile)
#   curl -H "Authorization: Bearer replace-me-viewer-0123456789abcdef" http://127.0.0.1:8080/api/v1/sites/room/sessions
#   open http://127.0.0.1:8080/#site=room and sign in with the viewer token
services:
  server:
    image: localhost/sonomap:latest
    ports:
      - "127.0.0.1:8080:8080"
    volumes:
      - sonomap-data:/var/lib/sonomap
      - ./examples/auth:/etc/sonomap/auth:ro
    environment:
      SONOMAP_LOG_FORMAT: json
  agent-r1:
    image: localhost/sonomap:latest
    depends_on: [server]
    command: [agent, simulate, --scenario, /usr/share/sonomap/scenarios/room7x4-onwall-2src.json, --server, "ws://server:8080",
              --site, room, --robot, r1, --realtime, --quiet, --spool, /var/lib/sonomap/spool-r1.db]
    environment:
      SONOMAP_TOKEN: replace-me-agent-r1-0123456789abcdef
    volumes:
      - agent-r1:/var/lib/sonomap
  agent-r2:
    image: localhost/sonomap:latest
    depends_on: [server]
    command: [agent, simulate, --scenario, /usr/share/sonomap/scenarios/room7x4-mixed.json, --server, "ws://server:8080",
              --site, room, --robot, r2, --realtime, --quiet, --spool, /var/lib/sonomap/spool-r2.db]
    environment:
      SONOMAP_TOKEN: replace-me-agent-r2-0123456789abcdef
    volumes:
      - agent-r2:/var/lib/sonomap
  agent-r3:
    image: localhost/sonomap:latest
    depends_on: [server]
    command: [agent, simulate, --scenario, /usr/share/sonomap/scenarios/room7x4-onwall-2src.json, --seed, "7",
              --server, "ws://server:8080", --site, room, --robot, r3, --realtime, --quiet, --spool, /var/lib/sonomap/spool-r3.db]
    environment:
      SONOMAP_TOKEN: replace-me-agent-r3-0123456789abcdef
    volumes:
      - agent-r3:/var/lib/sonomap
volumes:
  sonomap-data:
  agent-r1:
  agent-r2:
  agent-r3:
