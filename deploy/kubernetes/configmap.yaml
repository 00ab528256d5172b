# safetymapd's JSON config file (keys are the flag names, see `safetymapd --help`).
apiVersion: v1
kind: ConfigMap
metadata:
  name: safetymapd-config
  labels:
    app.kubernetes.io/name: safetymap
data:
  safetymapd.json: |
    {
      "listen": "0.0.0.0:50051",
      "db": "/data/safetymap.db",
      "threads": 8,
      "build-threads": 2,
      "max-queue": 256,
      "map-cache-bytes": 536870912,
      "log-format": "json",
      "log-level": "info",
      "shutdown-grace": 20
    }
