# One replica: the database is one SQLite file on a ReadWriteOnce volume (Recreate, not rolling).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: safetymap
  labels:
    app.kubernetes.io/name: safetymap
spec:
  replicas: 1
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: safetymap
  template:
    metadata:
      labels:
        app.kubernetes.io/name: safetymap
    spec:
      automountServiceAccountToken: false
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: safetymapd
          image: safetymap:0.1.0
          imagePullPolicy: IfNotPresent
          args: ["--config", "/etc/safetymap/safetymapd.json"]
          env:
            - name: SAFETYMAP_ROBOTS_DIR
              value: /opt/safetymap/robots
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 2
            failureThreshold: 30
          livenessProbe:
            grpc:
              port: 50051
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          readinessProbe:
            grpc:
              port: 50051
              service: safetymap.v1.SafetyMap
            periodSeconds: 5
            timeoutSeconds: 3
          resources:
            requests:
              cpu: 500m
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            runAsNonRoot: true
            privileged: false
            capabilities:
              drop: [ALL]
            seccompProfile:
              type: RuntimeDefault
          volumeMounts:
            - name: data
              mountPath: /data
            - name: config
              mountPath: /etc/safetymap
              readOnly: true
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: safetymap-data
        - name: config
          configMap:
            name: safetymapd-config
        - name: tmp
          emptyDir:
            sizeLimit: 64Mi
