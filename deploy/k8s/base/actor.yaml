# Actors: stateless rollout workers. Each joins the learner, receives the run's settings,
# the dataset path and the reward-server address, then pulls rollout tasks until killed.
# Scale freely: `kubectl scale deploy/actor --replicas=N`.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: actor
  labels:
    app.kubernetes.io/name: actor
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: actor
  template:
    metadata:
      labels:
        app.kubernetes.io/name: actor
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      # A killed actor loses at most its task in flight; the learner hands it out again.
      terminationGracePeriodSeconds: 10
      containers:
        - name: actor
          image: foundobj
          imagePullPolicy: IfNotPresent
          command: ["actor"]
          args:
            - --learner=http://learner:50052
            - --reward=http://reward-server:50051
            - --dataset=/data/dataset
            - --id=$(POD_NAME)
            - --threads=2
          env:
            - name: POD_NAME
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            - name: HOME
              value: /tmp
            # The shared token (sent to the learner and the reward servers);
            # see deploy/README.md, Security.
            - name: FOUNDOBJ_TOKEN
              valueFrom:
                secretKeyRef:
                  name: foundobj-token
                  key: token
            - name: RUST_LOG
              value: info
          # No probes: an actor serves nothing; it exits non-zero when the learner stays
          # unreachable and the restart policy brings it back.
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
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
        - name: tmp
          emptyDir:
            sizeLimit: 1Gi
        - name: dshm
          emptyDir:
            medium: Memory
            sizeLimit: 1Gi
