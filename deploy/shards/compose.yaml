# Three sonomap-server shards behind HAProxy, six sites across them
# (sites.map: room and lab on s1, hall and store on s2, yard and office on
# s3), one simulated robot a site streaming through the proxy, all with one
# token file (./auth). README.md here says how it routes, what a shard's
# failure looks like, and how a site moves. Build both images first:
#   podman build --format docker -f deploy/Containerfile -t localhost/sonomap:latest .
#   podman build --format docker -f deploy/Containerfile --target proxy -t localhost/sonomap-proxy:latest .
#   podman-compose -f deploy/shards/compose.yaml up -d
#   curl -H "Authorization: Bearer replace-me-viewer-0123456789abcdef" http://127.0.0.1:8090/api/v1/sites
#   curl -H "Authorization: Bearer replace-me-viewer-0123456789abcdef" http://127.0.0.1:8090/api/v1/shards
# SONOMAP_IMAGE, SONOMAP_PROXY_IMAGE, SONOMAP_PROXY_PORT and SONOMAP_SITES_MAP
# override the images, the published port and the site map (the container
# tests set them).
services:
  proxy:
    image: ${SONOMAP_PROXY_IMAGE:-localhost/sonomap-proxy:latest}
    depends_on: [sonomap-s1, sonomap-s2, sonomap-s3]
    ports:
      - "127.0.0.1:${SONOMAP_PROXY_PORT:-8090}:8080"
    volumes:
      - ${SONOMAP_SITES_MAP:-./sites.map}:/etc/haproxy/sites.map:ro
  sonomap-s1:
    image: ${SONOMAP_IMAGE:-localhost/sonomap:latest}
    command: [--shard-name, s1, --shard-peers, "s2=http://sonomap-s2:8080,s3=http://sonomap-s3:8080"]
    volumes:
      - data-s1:/var/lib/sonomap
      - ./auth:/etc/sonomap/auth:ro
    environment:
      SONOMAP_LOG_FORMAT: json
      SONOMAP_PEER_TOKEN: replace-me-viewer-0123456789abcdef
  sonomap-s2:
    image: ${SONOMAP_IMAGE:-localhost/sonomap:latest}
    command: [--shard-name, s2, --shard-peers, "s1=http://sonomap-s1:8080,s3=http://sonomap-s3:8080"]
    volumes:
      - data-s2:/var/lib/sonomap
      - ./auth:/etc/sonomap/auth:ro
    environment:
      SONOMAP_LOG_FORMAT: json
      SONOMAP_PEER_TOKEN: replace-me-viewer-0123456789abcdef
  sonomap-s3:
    image: ${SONOMAP_IMAGE:-localhost/sonomap:latest}
    command: [--shard-name, s3, --shard-peers, "s1=http://sonomap-s1:8080,s2=http://sonomap-s2:8080"]
    volumes:
      - data-s3:/var/lib/sonomap
      - ./auth:/etc/sonomap/auth:ro
    environment:
      SONOMAP_LOG_FORMAT: json
      SONOMAP_PEER_TOKEN: replace-me-viewer-0123456789abcdef
  agent-room:
    image: ${SONOMAP_IMAGE:-localhost/sonomap:latest}
    depends_on: [proxy]
    command: [agent, simulate, --scenario, /usr/share/sonomap/scenarios/room7x4-onwall-2src.json, --server, "ws://proxy:8080",
              --site, room, --robot, r1, --realtime, --quiet, --spool, /var/lib/sonomap/spool.db]
    environment:
      SONOMAP_TOKEN: replace-me-agent-r1-0123456789abcdef
    volumes:
      - agent-room:/var/lib/sonomap
  agent-lab:
    image: ${SONOMAP_IMAGE:-localhost/sonomap:latest}
    depends_on: [proxy]
    command: [agent, simulate, --scenario, /usr/share/sonomap/scenarios/room7x4-mixed.json, --server, "ws://proxy:8080",
              --site, lab, --robot, r2, --realtime, --quiet, --spool, /var/lib/sonomap/spool.db]
    environment:
      SONOMAP_TOKEN: replace-me-agent-r2-0123456789abcdef
    volumes:
      - agent-lab:/var/lib/sonomap
  agent-hall:
    image: ${SONOMAP_IMAGE:-localhost/sonomap:latest}
    depends_on: [proxy]
    command: [agent, simulate, --scenario, /usr/share/sonomap/scenarios/room7x4-isolated.json, --server, "ws://proxy:8080",
              --site, hall, --robot, r3, --realtime, --quiet, --spool, /var/lib/sonomap/spool.db]
    environment:
      SONOMAP_TOKEN: replace-me-agent-r3-0123456789abcdef
    volumes:
      - agent-hall:/var/lib/sonomap
  agent-store:
    image: ${SONOMAP_IMAGE:-localhost/sonomap:latest}
    depends_on: [proxy]
    command: [agent, simulate, --scenario, /usr/share/sonomap/scenarios/room7x4-lowwalls-1src.json, --server, "ws://proxy:8080",
              --site, store, --robot, r4, --realtime, --quiet, --spool, /var/lib/sonomap/spool.db]
    environment:
      SONOMAP_TOKEN: replace-me-agent-r4-0123456789abcdef
    volumes:
      - agent-store:/var/lib/sonomap
  agent-yard:
    image: ${SONOMAP_IMAGE:-localhost/sonomap:latest}
    depends_on: [proxy]
    command: [agent, simulate, --scenario, /usr/share/sonomap/scenarios/room7x4-lowwalls-2src.json, --server, "ws://proxy:8080",
              --site, yard, --robot, r5, --realtime, --quiet, --spool, /var/lib/sonomap/spool.db]
    environment:
      SONOMAP_TOKEN: replace-me-agent-r5-0123456789abcdef
    volumes:
      - agent-yard:/var/lib/sonomap
  agent-office:
    image: ${SONOMAP_IMAGE:-localhost/sonomap:latest}
    depends_on: [proxy]
    command: [agent, simulate, --scenario, /usr/share/sonomap/scenarios/room7x4-onwall-3src.json, --server, "ws://proxy:8080",
              --site, office, --robot, r6, --realtime, --quiet, --spool, /var/lib/sonomap/spool.db]
    environment:
      SONOMAP_TOKEN: replace-me-agent-r6-0123456789abcdef
    volumes:
      - agent-office:/var/lib/sonomap
volumes:
  data-s1:
  data-s2:
  data-s3:
  agent-room:
  agent-lab:
  agent-hall:
  agent-store:
  agent-yard:
  agent-office:
