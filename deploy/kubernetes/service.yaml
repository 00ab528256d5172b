apiVersion: v1
kind: Service
metadata:
  name: safetymap
  labels:
    app.kubernetes.io/name: safetymap
spec:
  selector:
    app.kubernetes.io/name: safetymap
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: grpc
