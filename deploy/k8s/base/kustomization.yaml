# foundobj on Kubernetes: learner (StatefulSet), reward servers (Deployment, headless
# Service), actors (Deployment), reading the dataset from the PersistentVolumeClaim `dataset`
# (deploy/k8s/dataset). Deploy an overlay (dev or gpu), or the base on CPU nodes.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/part-of: foundobj
    includeSelectors: false
    includeTemplates: true
resources:
  - learner.yaml
  - reward-server.yaml
  - actor.yaml
configMapGenerator:
  # A content hash is appended to the name, so a changed config rolls the pods.
  - name: foundobj-config
    files:
      - train.toml
      - reward.toml
images:
  - name: foundobj
    newName: foundobj
    newTag: "0.1.0"
