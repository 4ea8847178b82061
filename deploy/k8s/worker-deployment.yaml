# Workers: stateless, as many as you like; they connect out to the coordinator's Service and pull
# tasks. Scale with `kubectl scale deployment/precog-worker --replicas=N`. A worker pod that
# dies loses its leased tasks, which the coordinator re-queues; SIGTERM hands them back.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: precog-worker
  labels:
    app.kubernetes.io/name: precog
    app.kubernetes.io/component: worker
spec:
  replicas: 4
  selector:
    matchLabels:
      app.kubernetes.io/name: precog
      app.kubernetes.io/component: worker
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 25%
      maxSurge: 25%
  template:
    metadata:
      labels:
        app.kubernetes.io/name: precog
        app.kubernetes.io/component: worker
    spec:
      securityContext:
        runAsUser: 10001
        runAsGroup: 10001
        runAsNonRoot: true
      terminationGracePeriodSeconds: 60
      containers:
        - name: worker
          image: precog-worker:latest
          imagePullPolicy: IfNotPresent
          args:
            - --connect
            - precog-coordinator:50051
            - --threads
            - "2"
          env:
            - name: RUST_LOG
              value: info
            - name: PRECOG_TOKEN
              valueFrom:
                secretKeyRef:
                  name: precog-token
                  key: token
          resources:
            requests:
              cpu: "2"
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
