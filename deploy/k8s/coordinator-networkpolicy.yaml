# Only the worker pods may reach the coordinator's gRPC port (where the cluster enforces
# NetworkPolicies); the token is still required on every call.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: precog-coordinator
  labels:
    app.kubernetes.io/name: precog
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: precog
      app.kubernetes.io/component: coordinator
  policyTypes: ["Ingress"]
  ingress:
    - from:
        - podSelector:
            matchLabels:
              app.kubernetes.io/name: precog
              app.kubernetes.io/component: worker
      ports:
        - port: grpc
          protocol: TCP
