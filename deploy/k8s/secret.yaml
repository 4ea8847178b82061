# The cluster's shared token, required by the coordinator on every call and sent by each worker.
# Replace the placeholder before applying, e.g.:
#   kubectl create secret generic precog-token \
#     --from-literal=token="$(head -c 16 /dev/urandom | od -An -tx1 | tr -d ' \n')" \
#     --dry-run=client -o yaml | kubectl apply -f -
apiVersion: v1
kind: Secret
metadata:
  name: precog-token
  labels:
    app.kubernetes.io/name: precog
type: Opaque
stringData:
  token: REPLACE-WITH-A-RANDOM-TOKEN
