# The SQLite database (one writer: keep replicas at 1, ReadWriteOnce).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: safetymap-data
  labels:
    app.kubernetes.io/name: safetymap
spec:
  accessModes: [ReadWriteOnce]
  resources:
    requests:
      storage: 5Gi
