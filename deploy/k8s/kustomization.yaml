# kubectl apply -k deploy/k8s   (namespace: add `namespace: NAME` here or use -n)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - secret.yaml
  - configmap.yaml
  - coordinator-service.yaml
  - coordinator-statefulset.yaml
  - worker-deployment.yaml
images:
  - name: precog-coordinator
    newTag: latest
  - name: precog-worker
    newTag: latest
