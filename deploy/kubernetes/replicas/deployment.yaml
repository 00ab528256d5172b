# Three replicas over one PostgreSQL database (the DSN and the password from the Secret
# safetymap-db). No volume of their own: every replica reads and writes the database, and
# PostgreSQL's notifications keep their caches in step (docs/storage.md, "PostgreSQL").
apiVersion: apps/v1
kind: Deployment
metadata:
  name: safetymapd
  labels:
    app.kubernetes.io/name: safetymap
    app.kubernetes.io/component: server
spec:
  replicas: 3
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 1
      maxSurge: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: safetymap
      app.kubernetes.io/component: server
  template:
    metadata:
      labels:
        app.kubernetes.io/name: safetymap
        app.kubernetes.io/component: server
    spec:
      automountServiceAccountToken: false
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        # Makes the Secret's files readable by the group 10001 (mode 0440); see initContainers.
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: safetymap
              app.kubernetes.io/component: server
      # safetymapd refuses a password file that group or others may read, and a Secret volume
      # under fsGroup is always group-readable: copy it to a memory volume with mode 0600.
      initContainers:
        - name: db-password
          image: safetymap:0.1.0
          imagePullPolicy: IfNotPresent
          command: ["install", "-m", "0600", "/etc/safetymap-db/password",
                    "/run/safetymap/db-password"]
          resources:
            requests:
              cpu: 10m
              memory: 16Mi
            limits:
              cpu: 100m
              memory: 32Mi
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
            - name: db-secret
              mountPath: /etc/safetymap-db
              readOnly: true
            - name: run
              mountPath: /run/safetymap
      containers:
        - name: safetymapd
          image: safetymap:0.1.0
          imagePullPolicy: IfNotPresent
          args: ["--config", "/etc/safetymap/safetymapd.json", "--db", "$(SAFETYMAP_DB)",
                 "--db-password-file", "/run/safetymap/db-password"]
          env:
            - name: SAFETYMAP_ROBOTS_DIR
              value: /opt/safetymap/robots
            - name: SAFETYMAP_DB
              valueFrom:
                secretKeyRef:
                  name: safetymap-db
                  key: dsn
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
          # SERVING once the database is open; it stays SERVING while the database is away
          # (cached robots and maps go on answering, the rest gets UNAVAILABLE).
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
            - name: config
              mountPath: /etc/safetymap
              readOnly: true
            - name: run
              mountPath: /run/safetymap
              readOnly: true
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: config
          configMap:
            name: safetymapd-replicas-config
        - name: db-secret
          secret:
            secretName: safetymap-db
            defaultMode: 0440
            items:
              - key: password
                path: password
        - name: run
          emptyDir:
            medium: Memory
            sizeLimit: 1Mi
        - name: tmp
          emptyDir:
            sizeLimit: 64Mi
