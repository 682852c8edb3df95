# The prepared dataset (a folder with dataset.toml, scenes/, optional gt/) that every pod of
# the base and the gpu overlay reads at /data/dataset, read-only. It must be reachable from
# every node that runs them, hence ReadWriteMany (NFS, CephFS, a cloud file store).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: dataset
  labels:
    app.kubernetes.io/name: dataset
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 50Gi
