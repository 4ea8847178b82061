# kubectl -n NAMESPACE apply -k deploy/k8s
# The token Secret is not in here, so that applying never overwrites a real token with the
# placeholder: create it first with `kubectl create secret` (see secret.yaml), or edit secret.yaml
# and `kubectl apply -f deploy/k8s/secret.yaml`.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - configmap.yaml
  - coordinator-service.yaml
  - coordinator-networkpolicy.yaml
  - coordinator-statefulset.yaml
  - worker-deployment.yaml
images:
  - name: precog-coordinator
    newTag: latest
  - name: precog-worker
    newTag: latest
