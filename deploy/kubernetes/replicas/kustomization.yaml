# kubectl apply -k deploy/kubernetes/replicas   (docs/deploy.md, "Replicas with PostgreSQL")
# Three safetymapd replicas over one PostgreSQL 15 database, a headless Service for the clients'
# round robin (dns:///safetymapd.NAMESPACE.svc.cluster.local:50051) and a PodDisruptionBudget.
# postgres.yaml is an example database; with a database of your own, drop it from the resources
# and set dsn= below to it.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - configmap.yaml
  - deployment.yaml
  - service.yaml
  - pdb.yaml
  - postgres.yaml
secretGenerator:
  # db-password: create it next to this file before applying (it is not in the repository):
  #   ( umask 077; openssl rand -base64 32 | tr -d '\n' > deploy/kubernetes/replicas/db-password )
  # The DSN carries no password; safetymapd gets it from the file (--db-password-file).
  - name: safetymap-db
    literals:
      - dsn=postgresql://safetymap@safetymap-postgres:5432/safetymap?sslmode=disable
    files:
      - password=db-password
