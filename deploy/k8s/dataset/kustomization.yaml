# The shared dataset volume of the base and the gpu overlay, kept apart from the workloads so
# that deleting them leaves the data: `kubectl apply -k deploy/k8s/dataset` once, fill it
# through the loader pod, then deploy an overlay.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/part-of: foundobj
    includeSelectors: false
    includeTemplates: true
resources:
  - pvc.yaml
  - loader.yaml
images:
  - name: foundobj
    newName: foundobj
    newTag: "0.1.0"
