# An example PostgreSQL 15 for the replicas: one pod with its own volume claim, reachable as
# safetymap-postgres:5432 inside the namespace. A production database (a managed service, an
# operator's cluster with standbys and backups) replaces it: see kustomization.yaml.
apiVersion: v1
kind: Service
metadata:
  name: safetymap-postgres
  labels:
    app.kubernetes.io/name: safetymap
    app.kubernetes.io/component: database
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: safetymap
    app.kubernetes.io/component: database
  ports:
    - name: postgres
      port: 5432
      targetPort: postgres
      protocol: TCP
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: safetymap-postgres
  labels:
    app.kubernetes.io/name: safetymap
    app.kubernetes.io/component: database
spec:
  serviceName: safetymap-postgres
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: safetymap
      app.kubernetes.io/component: database
  template:
    metadata:
      labels:
        app.kubernetes.io/name: safetymap
        app.kubernetes.io/component: database
    spec:
      automountServiceAccountToken: false
      terminationGracePeriodSeconds: 60
      securityContext:
        # The image's postgres user; fsGroup makes the volume and the Secret readable by it.
        runAsNonRoot: true
        runAsUser: 999
        runAsGroup: 999
        fsGroup: 999
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: postgres
          image: postgres:15-bookworm
          imagePullPolicy: IfNotPresent
          env:
            - name: POSTGRES_USER
              value: safetymap
            - name: POSTGRES_DB
              value: safetymap
            - name: POSTGRES_PASSWORD_FILE
              value: /etc/postgres-secret/password
            # A subdirectory: the volume's root may hold lost+found, which initdb refuses.
            - name: PGDATA
              value: /var/lib/postgresql/data/pgdata
          ports:
            - name: postgres
              containerPort: 5432
              protocol: TCP
          # Over TCP: the first start's socket-only setup server must not count as ready.
          startupProbe:
            exec:
              command: ["pg_isready", "--host", "127.0.0.1", "--username", "safetymap",
                        "--dbname", "safetymap"]
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            exec:
              command: ["pg_isready", "--host", "127.0.0.1", "--username", "safetymap",
                        "--dbname", "safetymap"]
            periodSeconds: 5
            timeoutSeconds: 3
          resources:
            requests:
              cpu: 250m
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
              mountPath: /var/lib/postgresql/data
            - name: db-secret
              mountPath: /etc/postgres-secret
              readOnly: true
            - name: socket
              mountPath: /var/run/postgresql
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: db-secret
          secret:
            secretName: safetymap-db
            defaultMode: 0440
            items:
              - key: password
                path: password
        - name: socket
          emptyDir:
            sizeLimit: 1Mi
        - name: tmp
          emptyDir:
            sizeLimit: 64Mi
  volumeClaimTemplates:
    - metadata:
        name: data
        labels:
          app.kubernetes.io/name: safetymap
          app.kubernetes.io/component: database
      spec:
        accessModes: [ReadWriteOnce]
        resources:
          requests:
            storage: 10Gi
