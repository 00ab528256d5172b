# safetymapd's JSON config file for the replicas (keys are the flag names, see
# `safetymapd --help`). The database is in the Deployment's args: --db from the Secret's DSN.
apiVersion: v1
kind: ConfigMap
metadata:
  name: safetymapd-replicas-config
  labels:
    app.kubernetes.io/name: safetymap
    app.kubernetes.io/component: server
data:
  safetymapd.json: |
    {
      "listen": "0.0.0.0:50051",
      "threads": 8,
      "build-threads": 2,
      "max-queue": 256,
      "map-cache-bytes": 536870912,
      "log-format": "json",
      "log-level": "info",
      "shutdown-grace": 20
    }
