# Stateless DEM workers: scale with `kubectl scale deployment femdem-rve-worker --replicas=N`
# (or the HorizontalPodAutoscaler below). One worker uses one core.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: femdem-rve-worker
  labels: {app: femdem, component: rve-worker}
spec:
  replicas: 4
  selector:
    matchLabels: {app: femdem, component: rve-worker}
  template:
    metadata:
      labels: {app: femdem, component: rve-worker}
    spec:
      terminationGracePeriodSeconds: 30
      containers:
        - name: rve-worker
          image: femdem/rve-worker:0.1.0
          args: ["femdem", "worker", "--broker", "tcp://femdem-api:5555", "--store", "redis://femdem-redis:6379/0"]
          env:
            - name: FEMDEM_KEYS_DIR        # the femdem-keys secret (see api.yaml)
              value: "/keys"
          livenessProbe:
            exec:
              command: ["python", "-c", "import os, time, sys; sys.exit(time.time() - os.path.getmtime('/tmp/femdem-worker.alive') > 15)"]
            periodSeconds: 10
          resources:
            requests: {cpu: "1", memory: 512Mi}
            limits: {cpu: "1", memory: 2Gi}
          volumeMounts:
            - name: keys
              mountPath: /keys
              readOnly: true
      securityContext:
        fsGroup: 10001
      volumes:
        - name: keys               # the workers' half: the server's public key and the client keypair
          secret:
            secretName: femdem-keys
            defaultMode: 0440
            items:
              - {key: server.key, path: server.key}
              - {key: client.key_secret, path: client.key_secret}
---
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: femdem-rve-worker
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: femdem-rve-worker
  minReplicas: 1
  maxReplicas: 64
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 80}
