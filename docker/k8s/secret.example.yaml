# The tokens Secret the primary and the replicas read (SMILED_TOKENS, SMILED_REPLICA_TOKEN).
# An example of its shape only: it is not in kustomization.yaml. Make the real one with
# random tokens (README, "Run with Kubernetes"):
#   kubectl create secret generic smiled-tokens \
#     --from-literal=tokens="admin:$A,ingest:$I,client:$C" --from-literal=replica-token="$A"
apiVersion: v1
kind: Secret
metadata:
  name: smiled-tokens
  labels:
    app.kubernetes.io/name: smiled
type: Opaque
stringData:
  tokens: "admin:replace-me-admin-0000,ingest:replace-me-ingest-000,client:replace-me-client-000"
  replica-token: "replace-me-admin-0000"
