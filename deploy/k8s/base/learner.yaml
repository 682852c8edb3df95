# The learner: one process that owns the policy, hands rollout tasks to the actors and writes
# the run folder (checkpoints/, pseudo/, metrics.csv) on its own volume. A StatefulSet with
# one replica keeps that volume across restarts; `--resume` continues from the last
# checkpoint found there.
apiVersion: v1
kind: Service
metadata:
  name: learner
  labels:
    app.kubernetes.io/name: learner
spec:
  # Headless: the StatefulSet's governing service; `learner:50052` resolves to the pod.
  clusterIP: None
  selector:
    app.kubernetes.io/name: learner
  ports:
    - name: grpc
      port: 50052
      targetPort: grpc
      protocol: TCP
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: learner
  labels:
    app.kubernetes.io/name: learner
spec:
  serviceName: learner
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: learner
  template:
    metadata:
      labels:
        app.kubernetes.io/name: learner
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      # A checkpoint is written at most every `checkpoint_every` iterations; give the
      # learner time to finish the one in flight on SIGTERM.
      terminationGracePeriodSeconds: 120
      containers:
        - name: learner
          image: foundobj
          imagePullPolicy: IfNotPresent
          command: ["learner"]
          args:
            - --dataset=/data/dataset
            - --run=/runs/foundobj
            - --listen=0.0.0.0:50052
            - --reward=http://reward-server:50051
            - --config=/etc/foundobj/train.toml
            - --resume
          env:
            - name: HOME
              value: /tmp
            # The shared token (required: the learner listens on 0.0.0.0);
            # see deploy/README.md, Security.
            - name: FOUNDOBJ_TOKEN
              valueFrom:
                secretKeyRef:
                  name: foundobj-token
                  key: token
            - name: RUST_LOG
              value: info
          ports:
            - name: grpc
              containerPort: 50052
              protocol: TCP
          # Loading the dataset and the first checkpoint can take a while: the startup
          # probe holds the others off for up to 10 minutes.
          startupProbe:
            grpc:
              port: 50052
              service: foundobj.v1.LearnerService
            periodSeconds: 5
            failureThreshold: 120
          readinessProbe:
            grpc:
              port: 50052
              service: foundobj.v1.LearnerService
            periodSeconds: 10
            failureThreshold: 3
          livenessProbe:
            grpc:
              port: 50052
              service: ""
            periodSeconds: 20
            timeoutSeconds: 5
            failureThreshold: 3
          resources:
            requests:
              cpu: "4"
              memory: 8Gi
            limits:
              cpu: "8"
              memory: 16Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: runs
              mountPath: /runs
            - name: dataset
              mountPath: /data
              readOnly: true
            - name: config
              mountPath: /etc/foundobj
              readOnly: true
            - name: tmp
              mountPath: /tmp
            - name: dshm
              mountPath: /dev/shm
      volumes:
        - name: dataset
          persistentVolumeClaim:
            claimName: dataset
            readOnly: true
        - name: config
          configMap:
            name: foundobj-config
        # iceoryx2 keeps its state in /tmp/iceoryx2; HOME points here too.
        - name: tmp
          emptyDir:
            sizeLimit: 1Gi
        # Shared-memory segments of iceoryx2 (within the pod only); the container
        # runtime's default /dev/shm is 64 MiB, too small for one 4 MiB publisher.
        - name: dshm
          emptyDir:
            medium: Memory
            sizeLimit: 2Gi
  volumeClaimTemplates:
    - metadata:
        name: runs
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 20Gi
