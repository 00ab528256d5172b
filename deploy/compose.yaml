# docker compose -f deploy/compose.yaml up   (docs/deploy.md)
# safetymapd with its database on a named volume, and a one-shot CLI container that registers a
# robot from the image's robots/ and builds its map once the server is healthy.
name: safetymap
services:
  safetymapd:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: safetymap:0.1.0
    # Only the cell's robot (below), not every shipped one.
    command: ["--config", "/etc/safetymap/safetymapd.json", "--no-shipped-robots"]
    ports:
      - "127.0.0.1:50051:50051"
    volumes:
      - safetymap-data:/data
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
    # Registering the same URDF again returns the stored robot; the map is built only once.
    command:
      - >-
        safetymap register --server safetymapd:50051 --name cell1_ur5e
        --urdf /opt/safetymap/robots/ur5e.urdf &&
        safetymap build-map --server safetymapd:50051 --robot cell1_ur5e --samples 20000
        --no-progress
    read_only: true
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]
    restart: "no"

volumes:
  safetymap-data:
