# SAFETYMAP_DB_PASSWORD_FILE=FILE docker compose -f deploy/compose.replicas.yaml up -d
# (docs/deploy.md, "Replicas with PostgreSQL"). PostgreSQL 15 and three safetymapd replicas over
# its one database, and a one-shot CLI container that reaches every replica through one name
# (dns:///safetymapd:50051: the service name resolves to every replica, calls go round robin).
#
# The database password is a file outside the tree (compose bind-mounts it as it is on the
# host): owned by uid 10001 (the image's user) with mode 0600, since safetymapd refuses a
# password file that group or others may read. PostgreSQL's entrypoint reads it as root.
name: safetymap-replicas
services:
  postgres:
    image: postgres:15-bookworm
    environment:
      POSTGRES_USER: safetymap
      POSTGRES_DB: safetymap
      POSTGRES_PASSWORD_FILE: /run/secrets/db_password
    secrets: [db_password]
    volumes:
      - postgres-data:/var/lib/postgresql/data
    shm_size: 256mb
    restart: unless-stopped
    # Over TCP: during its first start the image runs a socket-only server to create the
    # database, which must not count as ready.
    healthcheck:
      test: ["CMD", "pg_isready", "--host", "127.0.0.1", "--username", "safetymap",
             "--dbname", "safetymap"]
      interval: 5s
      timeout: 3s
      start_period: 30s
      retries: 5

  safetymapd:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: safetymap:0.1.0
    deploy:
      replicas: 3
    # The password is not in the DSN: --db-password-file passes it to libpq apart from it. The
    # compose network is private to this project; a database elsewhere wants sslmode=verify-full.
    command: ["--config", "/etc/safetymap/safetymapd.json",
              "--db", "postgresql://safetymap@postgres:5432/safetymap?sslmode=disable",
              "--db-password-file", "/run/secrets/db_password"]
    secrets: [db_password]
    depends_on:
      postgres:
        condition: service_healthy
    # One free loopback port per replica: `docker compose port --index N safetymapd 50051`.
    ports:
      - "127.0.0.1::50051"
    read_only: true
    tmpfs: [/tmp]
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]
    restart: unless-stopped
    healthcheck:
      test: ["CMD", "safetymap", "health", "--server", "127.0.0.1:50051", "--deadline", "3"]
      interval: 10s
      timeout: 5s
      start_period: 20s
      retries: 3

  register-cell-robot:
    image: safetymap:0.1.0
    depends_on:
      safetymapd:
        condition: service_healthy
    entrypoint: ["/bin/sh", "-c"]
    # Each call may land on another replica: one that has not seen the robot registered on
    # another reads it from the database.
    command:
      - >-
        safetymap register --server dns:///safetymapd:50051 --name cell1_ur5e
        --urdf /opt/safetymap/robots/ur5e.urdf &&
        safetymap build-map --server dns:///safetymapd:50051 --robot cell1_ur5e --samples 20000
        --no-progress &&
        safetymap robots --server dns:///safetymapd:50051 --robot cell1_ur5e
    read_only: true
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]
    restart: "no"

secrets:
  db_password:
    file: ${SAFETYMAP_DB_PASSWORD_FILE:?name the database password file (docs/deploy.md)}

volumes:
  postgres-data:
