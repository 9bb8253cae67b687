# Redis for RVE snapshots: append-only file on, noeviction (an evicted committed snapshot is lost data).
apiVersion: v1
kind: Service
metadata:
  name: femdem-redis
  labels: {app: femdem, component: redis}
spec:
  clusterIP: None
  selector: {app: femdem, component: redis}
  ports:
    - name: redis
      port: 6379
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: femdem-redis
  labels: {app: femdem, component: redis}
spec:
  serviceName: femdem-redis
  replicas: 1
  selector:
    matchLabels: {app: femdem, component: redis}
  template:
    metadata:
      labels: {app: femdem, component: redis}
    spec:
      containers:
        - name: redis
          image: redis:7.2
          args: ["--appendonly", "yes", "--appendfsync", "everysec", "--maxmemory-policy", "noeviction", "--save", ""]
          ports:
            - containerPort: 6379
          readinessProbe:
            exec: {command: ["redis-cli", "ping"]}
            periodSeconds: 5
          resources:
            requests: {cpu: 250m, memory: 1Gi}
            limits: {memory: 4Gi}
          volumeMounts:
            - name: data
              mountPath: /data
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
