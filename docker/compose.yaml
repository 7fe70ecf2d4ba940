# procbaked behind nginx: `docker compose -f docker/compose.yaml up -d` from the repository
# root, after writing docker/tokens.txt (`token tenant` per line, e.g. from `openssl rand -hex 24`).
# Only nginx is published; procbaked is reachable on the internal network alone.
name: procbake
services:
  procbaked:
    build: { context: .., dockerfile: docker/Dockerfile }
    restart: unless-stopped
    volumes:
      - procbake-data:/data          # SQLite + artifacts: keep it on a persistent volume
    secrets:
      - procbake_tokens
    networks: [internal]
    stop_grace_period: 60s           # SIGTERM finishes or requeues running bakes
    read_only: true
    tmpfs: [/tmp]
    # The sandboxed POV-Ray verification (bubblewrap) needs user namespaces and a fresh
    # /proc: docker/README.md says why these options and what they leave open.
    cap_drop: [ALL]
    security_opt:
      - "no-new-privileges:true"
      - "seccomp=./seccomp-bwrap.json"
      - "systempaths=unconfined"
  nginx:
    build: { context: .., dockerfile: docker/nginx.Dockerfile }
    restart: unless-stopped
    depends_on:
      procbaked: { condition: service_healthy }
    ports:
      - "8080:8080"
      # - "8443:8443"                # optional TLS: uncomment here and in nginx.conf
    # volumes:
    #   - ./tls:/etc/nginx/tls:ro    # cert.pem, key.pem
    networks: [internal, default]
networks:
  internal: { internal: true }
volumes:
  procbake-data: {}
secrets:
  procbake_tokens:
    file: ./tokens.txt
