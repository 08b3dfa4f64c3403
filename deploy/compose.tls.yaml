# TLS at the proxy, on top of deploy/compose.yaml:
#
#   docker compose -f deploy/compose.yaml -f deploy/compose.tls.yaml up -d
#
# with the certificate and its key in deploy/tls/ (FDS_TLS_DIR) as fullchain.pem and
# privkey.pem, and FDS_PUBLIC_URL=https://NAME:PORT.  The proxy then also listens on
# FDS_PUBLISH_TLS (default 127.0.0.1:8443) and marks the token's cookie Secure there.
services:
  proxy:
    ports:
      - "${FDS_PUBLISH_TLS:-127.0.0.1:8443}:443"
    volumes:
      - ./nginx-tls.conf:/etc/nginx/conf.d/tls.conf:ro
      - ${FDS_TLS_DIR:-./tls}:/etc/nginx/tls:ro
