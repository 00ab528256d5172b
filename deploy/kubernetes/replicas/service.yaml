# Headless: the name resolves to every ready replica's address, so that clients balance their
# calls over all of them (--server dns:///safetymapd.NAMESPACE.svc.cluster.local:50051). A
# ClusterIP Service would pin each gRPC connection, and so each client, to one replica.
apiVersion: v1
kind: Service
metadata:
  name: safetymapd
  labels:
    app.kubernetes.io/name: safetymap
    app.kubernetes.io/component: server
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: safetymap
    app.kubernetes.io/component: server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: grpc
