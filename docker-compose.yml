# PrefLab for an online study: PostgreSQL 16 and the study server behind your
# reverse proxy (TLS there). See docs/deployment.md; it has not been run on the
# machines PrefLab is developed on, which have no Docker engine.
#
#   $EDITOR .env          # the variables below (docs/deployment.md has an example)
#   docker compose up -d --build
#   docker compose run --rm app preflab robots build --domain all
#   docker compose run --rm app preflab clips prerender --domain jaco-handover
#
# Values come from .env (or the shell); the ones marked ":?" must be set.
name: preflab

services:
  db:
    image: postgres:16
    restart: unless-stopped
    environment:
      POSTGRES_DB: preflab
      POSTGRES_USER: preflab
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in .env}
    volumes:
      - db-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U preflab -d preflab"]
      interval: 5s
      timeout: 5s
      retries: 12
      start_period: 10s

  app:
    build: .
    image: preflab:latest
    restart: unless-stopped
    depends_on:
      db:
        condition: service_healthy
    environment:
      PREFLAB_DATABASE_URL: postgresql+psycopg://preflab:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in .env}@db:5432/preflab
      PREFLAB_ADMIN_TOKEN: ${PREFLAB_ADMIN_TOKEN:?set PREFLAB_ADMIN_TOKEN in .env}
      PREFLAB_PUBLIC_URL: ${PREFLAB_PUBLIC_URL:?set PREFLAB_PUBLIC_URL in .env (the https address participants use)}
      PREFLAB_DOMAINS_DIR: /data/domains
      PREFLAB_CLIP_CACHE_DIR: /data/clips
      PREFLAB_CLIPS_ENABLED: ${PREFLAB_CLIPS_ENABLED:-true}
      PREFLAB_CLIP_JOBS: ${PREFLAB_CLIP_JOBS:-1}
      # X-Forwarded-* is believed only from these addresses: the host's reverse
      # proxy reaches the container from the Docker bridge's gateway.
      PREFLAB_TRUSTED_PROXIES: ${PREFLAB_TRUSTED_PROXIES:-172.16.0.0/12}
    command:
      - sh
      - -c
      - preflab db upgrade && exec preflab serve --host 0.0.0.0 --port 8000 --workers ${PREFLAB_WORKERS:-2}
    ports:
      # Loopback only: the reverse proxy on this host terminates TLS and forwards here.
      - "127.0.0.1:${PREFLAB_PORT:-8000}:8000"
    volumes:
      - domains:/data/domains
      - clips:/data/clips
    healthcheck:
      test:
        - CMD
        - python
        - -c
        - "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=4)"
      interval: 10s
      timeout: 5s
      retries: 6
      start_period: 30s

volumes:
  db-data:
  domains:
  clips:
