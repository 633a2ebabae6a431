# The primary (DESIGN §10): the one instance that owns SQLite and ingest, so a StatefulSet
# of exactly one with its database on a PersistentVolumeClaim. Ready on /healthz, not
# /readyz: the primary answers 503 on /readyz until its first model exists, and ingest
# must reach it before that.
apiVersion: v1
kind: Service
metadata:
  name: smiled-primary
  labels:
    app.kubernetes.io/name: smiled
    app.kubernetes.io/component: primary
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: smiled
    app.kubernetes.io/component: primary
  ports:
    - name: http
      port: 8080
      targetPort: http
---
# The StatefulSet's governing (headless) Service: stable pod DNS, smiled-primary-0.
apiVersion: v1
kind: Service
metadata:
  name: smiled-primary-pods
  labels:
    app.kubernetes.io/name: smiled
    app.kubernetes.io/component: primary
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: smiled
    app.kubernetes.io/component: primary
  ports:
    - name: http
      port: 8080
      targetPort: http
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: smiled-primary
  labels:
    app.kubernetes.io/name: smiled
    app.kubernetes.io/component: primary
spec:
  serviceName: smiled-primary-pods
  # One writer of the database: never scale this up.
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: smiled
      app.kubernetes.io/component: primary
  template:
    metadata:
      labels:
        app.kubernetes.io/name: smiled
        app.kubernetes.io/component: primary
    spec:
      terminationGracePeriodSeconds: 20
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
        - name: smiled
          image: smiled:latest
          imagePullPolicy: IfNotPresent
          args: ["serve"]
          env:
            - name: SMILED_TOKENS
              valueFrom:
                secretKeyRef:
                  name: smiled-tokens
                  key: tokens
            - name: SMILED_DEMO
              value: "false"
          ports:
            - name: http
              containerPort: 8080
          startupProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 5
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /var/lib/smiled
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir: {}
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 1Gi
