# The multi-process deployment: the API, 2 workers and PostgreSQL (the queue is the
# jobs table; workers claim with FOR UPDATE SKIP LOCKED).
#   cp docker/.env.example docker/.env   # then set POSTGRES_PASSWORD there (or export it)
#   docker compose -f docker/compose.yaml -p modsynth up --build
# The PostgreSQL credentials come from the environment or docker/.env (compose reads the .env
# beside this file); none is written here, and `up` stops with a message when the password is unset.

x-modsynth: &modsynth
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: modsynth:latest
  environment:
    # the password goes into a URL: use URL-safe characters (or percent-encode them)
    MODSYNTH_DATABASE_URL: "postgresql+psycopg://${POSTGRES_USER:-modsynth}:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in docker/.env or the environment}@db:5432/${POSTGRES_DB:-modsynth}"
    MODSYNTH_GRACE_S: "20"
  restart: unless-stopped

services:
  db:
    image: postgres:16
    environment:
      POSTGRES_USER: ${POSTGRES_USER:-modsynth}
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in docker/.env or the environment}
      POSTGRES_DB: ${POSTGRES_DB:-modsynth}
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U \"$$POSTGRES_USER\" -d \"$$POSTGRES_DB\""]
      interval: 2s
      timeout: 3s
      retries: 30
    restart: unless-stopped

  api:
    <<: *modsynth
    command: ["serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "0"]
    ports:
      - "127.0.0.1:8000:8000"
    depends_on:
      db:
        condition: service_healthy

  worker:
    <<: *modsynth
    command: ["worker"]
    deploy:
      replicas: 2
    # longer than MODSYNTH_GRACE_S: a running design may finish, else it is handed back
    stop_grace_period: 30s
    healthcheck:
      disable: true
    depends_on:
      db:
        condition: service_healthy
      api:
        condition: service_started

volumes:
  pgdata: {}
