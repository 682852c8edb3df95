# GPU nodes: the learner and the reward servers get one NVIDIA GPU each and run the image
# built with the `cuda` feature (deploy/Dockerfile, --build-arg CUDA=1, tag suffix -cuda);
# actors stay on CPU nodes. `kubectl apply -k deploy/k8s/overlays/gpu`.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
images:
  - name: foundobj
    newName: foundobj
    newTag: "0.1.0-cuda"
configMapGenerator:
  # The base's training config on `device = "cuda:0"` (validate-deploy.sh checks that this
  # is the only difference).
  - name: foundobj-config
    behavior: merge
    files:
      - train.toml
patches:
  - path: gpu.yaml
  # The centre field on the pod's GPU.
  - target:
      kind: Deployment
      name: reward-server
    patch: |-
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --cuda=0
