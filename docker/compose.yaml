# The multi-process deployment: the API, 2 workers and PostgreSQL (the queue is the
# jobs table; workers claim with FOR UPDATE SKIP LOCKED).
#   docker compose -f docker/compose.yaml -p modsynth up --build

x-modsynth: &modsynth
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: modsynth:latest
  environment:
    MODSYNTH_DATABASE_URL: postgresql+psycopg://modsynth:modsynth@db:5432/modsynth
    MODSYNTH_GRACE_S: "20"
  restart: unless-stopped

services:
  db:
    image: postgres:16
    environment:
      POSTGRES_USER: modsynth
      POSTGRES_PASSWORD: modsynth
      POSTGRES_DB: modsynth
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U modsynth -d modsynth"]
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
