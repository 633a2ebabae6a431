# kubectl apply -k docker/k8s (after the Secrets smiled-tokens and smiled-tls exist; see
# README, "Run with Kubernetes"). Set the image you pushed with `kustomize edit set image`.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - primary.yaml
  - replicas.yaml
  - nginx-configmap.yaml
  - nginx.yaml
images:
  - name: smiled
    newTag: latest
