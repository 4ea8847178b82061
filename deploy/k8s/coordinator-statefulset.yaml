# One coordinator, remote workers only, with its results and checkpoints on a PersistentVolume.
# A restarted pod resumes the run from its checkpoint (precog-coordinator-start); once the run is
# complete the pod stays up holding the results, to be copied out with
#   kubectl cp precog-coordinator-0:/data/run ./run
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: precog-coordinator
  labels:
    app.kubernetes.io/name: precog
    app.kubernetes.io/component: coordinator
spec:
  serviceName: precog-coordinator
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: precog
      app.kubernetes.io/component: coordinator
  template:
    metadata:
      labels:
        app.kubernetes.io/name: precog
        app.kubernetes.io/component: coordinator
    spec:
      securityContext:
        runAsUser: 10001
        runAsGroup: 10001
        runAsNonRoot: true
        fsGroup: 10001
      terminationGracePeriodSeconds: 30
      containers:
        - name: coordinator
          image: precog-coordinator:latest
          imagePullPolicy: IfNotPresent
          command: ["/usr/bin/tini", "--", "/usr/local/bin/precog-coordinator-start"]
          args:
            - --config
            - /etc/precog/run.toml
            - --listen
            - 0.0.0.0:50051
            - --local-workers
            - "0"
          env:
            - name: PRECOG_RUN_DIR
              value: /data/run
            - name: PRECOG_HOLD_WHEN_DONE
              value: "1"
            - name: RUST_LOG
              value: info
            - name: PRECOG_TOKEN
              valueFrom:
                secretKeyRef:
                  name: precog-token
                  key: token
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
          readinessProbe:
            tcpSocket:
              port: grpc
            periodSeconds: 5
          resources:
            requests:
              cpu: 500m
              memory: 512Mi
            limits:
              memory: 4Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: results
              mountPath: /data
            - name: run-config
              mountPath: /etc/precog
              readOnly: true
      volumes:
        - name: run-config
          configMap:
            name: precog-run
  volumeClaimTemplates:
    - metadata:
        name: results
        labels:
          app.kubernetes.io/name: precog
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
