# atg: one service (the only owner of the database) and N sim workers talking HTTP to it.
#   docker compose up --scale worker=4                      # SQLite in a volume (default)
#   ATG_DATABASE_URL=postgresql+psycopg://atg:atg@postgres:5432/atg \
#     docker compose --profile postgres up --scale worker=4 # with a PostgreSQL server
# Set ATG_API_TOKEN in the environment (or an .env file) before starting; workers send it.
# The service's port is published on loopback only; set ATG_BIND=0.0.0.0 to expose it.
name: atg

x-common-env: &common-env
  ATG_API_TOKEN: ${ATG_API_TOKEN:?set ATG_API_TOKEN to a long random string}

services:
  service:
    build: .
    image: atg:latest
    command: ["atg-service", "serve", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      <<: *common-env
      ATG_DATABASE_URL: ${ATG_DATABASE_URL:-sqlite:////data/atg.db}
      # The workers reach it as "service"; add the name you browse it by (a JSON list).
      ATG_TRUSTED_HOSTS: ${ATG_TRUSTED_HOSTS:-["localhost", "127.0.0.1", "[::1]", "service"]}
    volumes:
      - atg-data:/data
    depends_on:
      postgres:  # only with --profile postgres: wait for it to accept connections
        condition: service_healthy
        required: false
    ports:
      - "${ATG_BIND:-127.0.0.1}:${ATG_PORT:-8000}:8000"
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8000/healthz"]
      interval: 10s
      timeout: 3s
      retries: 5
      start_period: 10s
    restart: unless-stopped

  worker:
    image: atg:latest
    command: ["atg-worker", "run", "--service", "http://service:8000"]
    environment:
      <<: *common-env
      MUJOCO_GL: egl
    depends_on:
      service:
        condition: service_healthy
    restart: unless-stopped

  postgres:
    profiles: ["postgres"]
    image: postgres:15
    environment:
      POSTGRES_USER: atg
      POSTGRES_PASSWORD: ${ATG_POSTGRES_PASSWORD:-atg}
      POSTGRES_DB: atg
    volumes:
      - atg-pg:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U atg -d atg"]
      interval: 5s
      timeout: 3s
      retries: 10

volumes:
  atg-data:
  atg-pg:
