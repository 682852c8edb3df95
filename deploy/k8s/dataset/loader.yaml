# A pod that mounts the dataset volume writable, to copy a prepared dataset in
# (`kubectl cp DATASET dataset-loader:/data/dataset`) or to make one with `foundobj`; delete
# it when the dataset is in place. See deploy/README.md.
apiVersion: v1
kind: Pod
metadata:
  name: dataset-loader
  labels:
    app.kubernetes.io/name: dataset-loader
spec:
  restartPolicy: Never
  securityContext:
    runAsNonRoot: true
    runAsUser: 10001
    runAsGroup: 10001
    fsGroup: 10001
    seccompProfile:
      type: RuntimeDefault
  containers:
    - name: loader
      image: foundobj
      imagePullPolicy: IfNotPresent
      command: ["sleep", "infinity"]
      env:
        - name: HOME
          value: /tmp
      resources:
        requests:
          cpu: 250m
          memory: 512Mi
        limits:
          cpu: "2"
          memory: 4Gi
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
      persistentVolumeClaim:
        claimName: dataset
    - name: tmp
      emptyDir:
        sizeLimit: 1Gi
