# Reward servers: score the actors' candidates (geometric centre field + semantic cut cost
# with per-scene cost banks). Several replicas may run; the headless service lets clients
# see every pod's address instead of one virtual IP.
apiVersion: v1
kind: Service
metadata:
  name: reward-server
  labels:
    app.kubernetes.io/name: reward-server
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: reward-server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
    - name: metrics
      port: 9100
      targetPort: metrics
      protocol: TCP
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: reward-server
  labels:
    app.kubernetes.io/name: reward-server
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: reward-server
  template:
    metadata:
      labels:
        app.kubernetes.io/name: reward-server
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9100"
        prometheus.io/path: /metrics
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      # On SIGTERM the server drains in-flight requests and writes its bank snapshot.
      terminationGracePeriodSeconds: 60
      containers:
        - name: reward-server
          image: foundobj
          imagePullPolicy: IfNotPresent
          command: ["reward-server"]
          args:
            - --dataset=/data/dataset
            - --listen=0.0.0.0:50051
            - --metrics-addr=0.0.0.0:9100
            - --center-field=/opt/foundobj/assets/center_field/small.safetensors
            - --config=/etc/foundobj/reward.toml
            # Cost banks survive a container restart (not a new pod: banks refill).
            - --snapshot=/var/lib/foundobj/banks.json
          env:
            - name: HOME
              value: /tmp
            # The shared token (required: the server listens on 0.0.0.0);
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
              containerPort: 50051
              protocol: TCP
            - name: metrics
              containerPort: 9100
              protocol: TCP
          startupProbe:
            grpc:
              port: 50051
              service: foundobj.v1.RewardService
            periodSeconds: 5
            failureThreshold: 60
          readinessProbe:
            grpc:
              port: 50051
              service: foundobj.v1.RewardService
            periodSeconds: 10
            failureThreshold: 3
          livenessProbe:
            grpc:
              port: 50051
              service: ""
            periodSeconds: 20
            timeoutSeconds: 5
            failureThreshold: 3
          resources:
            requests:
              cpu: "2"
              memory: 4Gi
            limits:
              cpu: "4"
              memory: 8Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: dataset
              mountPath: /data
              readOnly: true
            - name: config
              mountPath: /etc/foundobj
              readOnly: true
            - name: state
              mountPath: /var/lib/foundobj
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
        - name: state
          emptyDir:
            sizeLimit: 1Gi
        - name: tmp
          emptyDir:
            sizeLimit: 1Gi
        # iceoryx2 segments for a shm:// listener (clients in the same pod only).
        - name: dshm
          emptyDir:
            medium: Memory
            sizeLimit: 2Gi
