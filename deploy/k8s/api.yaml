# The REST API with the macro driver and the broker (one replica: it owns the runs it drives).
# The broker port is CURVE-authenticated: create the keys once with
#   femdem keys --out keys && kubectl create secret generic femdem-keys --from-file=keys/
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
            - name: FEMDEM_KEYS_DIR        # as in docker-compose.yml: CURVE keys of the broker port
              value: "/keys"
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
            - name: keys
              mountPath: /keys
              readOnly: true
      securityContext:
        fsGroup: 10001             # the images' user reads the keys (mode 0440)
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: femdem-api-data
        - name: keys               # the broker's half: its keypair and the client public keys it allows
          secret:
            secretName: femdem-keys
            defaultMode: 0440
            items:
              - {key: server.key_secret, path: server.key_secret}
              - {key: client.key, path: client.key}
