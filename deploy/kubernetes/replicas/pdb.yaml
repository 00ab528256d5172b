# A voluntary disruption (a node drain) takes at most one replica at a time.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: safetymapd
  labels:
    app.kubernetes.io/name: safetymap
    app.kubernetes.io/component: server
spec:
  minAvailable: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: safetymap
      app.kubernetes.io/component: server
