# FDS Planner for a class: two replicas of the image behind nginx, one command up
# (from the checkout's top folder; docs/deployment.md, "Replicas behind nginx"):
#
#   docker compose -f deploy/compose.yaml up -d
#
# then hand out the address the replicas print (docker compose -f deploy/compose.yaml
# logs fds-1): FDS_PUBLIC_URL with the token, which both replicas share (kept on the
# volume fds-data).  Settings, from the environment or a .env file beside this one:
#   FDS_PUBLISH       where the proxy listens (default 127.0.0.1:8080, this machine
#                     only; 0.0.0.0:8080 for the class's network)
#   FDS_PUBLIC_URL    the address students open (default http://localhost:8080)
#   FDS_ALLOW_HOSTS   the host name students use, when it is a name and not an address
#   FDS_MAX_SESSIONS  sessions per replica (default 40, the image's)
#   FDS_SCENARIO      the lesson's preset or a scenario file (default paper-static)
#   FDS_NGINX_IMAGE   the proxy's image (default the official nginx)
# A third replica: copy the fds-2 block as fds-3, and add "server fds-3:8080;" to
# deploy/nginx.conf.  TLS: add -f deploy/compose.tls.yaml (see that file).

x-fds: &fds
  image: fds-planner
  build: ..
  restart: unless-stopped
  command: ["serve", "--scenario", "${FDS_SCENARIO:-paper-static}"]
  environment:
    FDS_TOKEN_FILE: /data/token
    FDS_PUBLIC_URL: ${FDS_PUBLIC_URL:-http://localhost:8080}
    FDS_ALLOW_HOSTS: ${FDS_ALLOW_HOSTS:-localhost}
    FDS_MAX_SESSIONS: ${FDS_MAX_SESSIONS:-40}
    # the proxy (looked up by its name): its X-Forwarded-For names the client in the log
    FDS_TRUSTED_PROXIES: proxy
  volumes:
    - fds-data:/data
  networks:
    - fds

services:
  fds-1: *fds
  fds-2: *fds
  proxy:
    image: ${FDS_NGINX_IMAGE:-docker.io/library/nginx:1.27}
    restart: unless-stopped
    depends_on:
      - fds-1
      - fds-2
    ports:
      - "${FDS_PUBLISH:-127.0.0.1:8080}:80"
    volumes:
      - ./nginx.conf:/etc/nginx/conf.d/default.conf:ro
      - ./fds-proxy.inc:/etc/nginx/fds-proxy.inc:ro
    networks:
      - fds

networks:
  fds: {}

volumes:
  fds-data:
