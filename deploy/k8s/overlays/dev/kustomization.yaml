# Development on a CPU cluster (kind, minikube, one workstation): small resources, a short
# run, and a synthetic dataset made inside every pod, so no storage beyond the learner's run
# volume is needed. `kubectl apply -k deploy/k8s/overlays/dev`.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
images:
  # The image built by deploy/Dockerfile; point newName at your registry to pull from it.
  - name: foundobj
    newName: foundobj
    newTag: "0.1.0"
configMapGenerator:
  # A short training run; reward.toml stays the base's.
  - name: foundobj-config
    behavior: merge
    files:
      - train.toml
patches:
  - path: synthetic-dataset.yaml
    target:
      kind: (StatefulSet|Deployment)
  - path: small.yaml
  # One rollout thread per actor, matching its CPU limit (the test fails loudly if the base's
  # arguments move).
  - target:
      kind: Deployment
      name: actor
    patch: |-
      - op: test
        path: /spec/template/spec/containers/0/args/4
        value: --threads=2
      - op: replace
        path: /spec/template/spec/containers/0/args/4
        value: --threads=1
