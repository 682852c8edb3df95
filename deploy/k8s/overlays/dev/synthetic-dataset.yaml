# Every pod makes the same synthetic dataset in its own emptyDir before it starts: the
# generator is deterministic (same seed, same bytes), so learner, reward servers and actors
# agree on every scene without shared storage. Applied to each workload by kustomization.yaml.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: any
spec:
  template:
    spec:
      initContainers:
        - name: synthetic-dataset
          image: foundobj
          imagePullPolicy: IfNotPresent
          command: ["/bin/sh", "-c"]
          args:
            - |
              set -eu
              if [ -f /data/dataset/dataset.toml ]; then
                echo "dataset present in /data/dataset"
                exit 0
              fi
              # Made aside and moved in whole: dataset.toml is written first, so an
              # interrupted run must not leave a half dataset at /data/dataset.
              rm -rf /data/.partial
              mkdir /data/.partial
              foundobj synth scenes --out /data/.partial/dataset --scenes 8 --seed 1
              mv /data/.partial/dataset /data/dataset
              rmdir /data/.partial
          env:
            - name: HOME
              value: /tmp
            # The scanned rooms fuse one 2 cm TSDF per room (~0.4 GiB each): one room at a
            # time keeps the job inside its limit on a node with many cores.
            - name: RAYON_NUM_THREADS
              value: "1"
          resources:
            requests:
              cpu: 500m
              memory: 1Gi
            limits:
              cpu: "1"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: dataset
              mountPath: /data
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: dataset
          persistentVolumeClaim: null
          emptyDir:
            sizeLimit: 1Gi
