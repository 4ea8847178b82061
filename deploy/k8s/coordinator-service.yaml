# The address the workers connect to: precog-coordinator:50051 (same namespace).
apiVersion: v1
kind: Service
metadata:
  name: precog-coordinator
  labels:
    app.kubernetes.io/name: precog
    app.kubernetes.io/component: coordinator
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: precog
    app.kubernetes.io/component: coordinator
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: grpc
