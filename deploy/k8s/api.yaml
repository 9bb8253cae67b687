# The REST API with the macro driver and the broker (one replica: it owns the runs it drives).
apiVersion: v1
kind: Service
metadata:
  name: femdem-api
  labels: {app: femdem, component: api}
spec:
  selector: {app: femdem, component: api}
  ports:
    - name: http
      port: 8000
    - name: broker
      port: 5555
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: femdem-api-data
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 5Gi
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: femdem-api
  labels: {app: femdem, component: api}
spec:
  replicas: 1
  strategy: {type: Recreate}
  selector:
    matchLabels: {app: femdem, component: api}
  template:
    metadata:
      labels: {app: femdem, component: api}
    spec:
      containers:
        - name: api
          image: femdem/api:0.1.0
          args: ["femdem", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "0",
                 "--store", "redis://femdem-redis:6379/0", "--broker", "tcp://0.0.0.0:5555", "--data", "/data"]
          ports:
            - containerPort: 8000
            - containerPort: 5555
          env:
            - name: FEMDEM_API_TOKEN
              valueFrom:
                secretKeyRef: {name: femdem-api-token, key: token, optional: true}
            - name: FEMDEM_INSECURE        # as in docker-compose.yml: no CURVE keys on the broker port
              value: "1"
          readinessProbe:
            httpGet: {path: /readyz, port: 8000}
            periodSeconds: 5
          livenessProbe:
            httpGet: {path: /healthz, port: 8000}
            periodSeconds: 10
          resources:
            requests: {cpu: "1", memory: 1Gi}
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: femdem-api-data
